"""The parameters that stand for the inlet's geometry start where the socket model puts it,
so a change to the model (a make measured, a standard sheet consulted) reaches the method."""

from ccs_pose import model
from ccs_pose.params import Params


def test_pin_depth_defaults_are_the_models():
    p = Params()
    assert p.pin_depth_mm == model.PIN_TIP_DEPTH_MM
    assert p.sleeve_pin_depth_mm == model.SLEEVE_PIN_TIP_DEPTH_MM


def test_every_dimension_names_its_source():
    for name, dim in model.DIMENSIONS.items():
        assert dim.source.split(" ")[0] in ("thesis", "assumed"), name
        assert dim.tolerance_mm >= 0, name


def test_the_rims_edge_depth_prior_is_the_socket_models_and_spans_every_rounding():
    """Where the rims' edges are assumed before a frame's depth shows it (and on frames without
    depth) comes from the socket's rounded rims, not from a renderer: the middle of their range,
    with a σ that reaches both ends of it."""
    p, lo_hi = Params(), model.RIM_CHAMFER_RANGE_MM
    assert p.rim_depth_mm == model.RIM_EDGE_DEPTH_MM == sum(lo_hi) / 2
    assert p.rim_depth_prior_sigma_mm == model.RIM_EDGE_DEPTH_SIGMA_MM
    assert p.rim_depth_mm - p.rim_depth_prior_sigma_mm <= lo_hi[0]
    assert p.rim_depth_mm + p.rim_depth_prior_sigma_mm >= lo_hi[1]
    assert Params.from_recorded('{"method": "robust"}').rim_depth_by_cells == 0  # an older recording as it ran
