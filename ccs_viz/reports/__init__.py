"""What an evaluation, a grid search or a run-to-run diff prints and draws: tables, figures,
the thesis's published numbers, and their Rerun recording."""
