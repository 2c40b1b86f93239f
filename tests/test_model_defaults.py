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
