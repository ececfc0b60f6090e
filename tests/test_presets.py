"""Presets: every shipped preset loads into its config dataclass; unknown keys, wrong types
and out-of-range values are rejected with a ConfigError naming file, field, value and the
allowed range."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from tipguard.control import CONTROLLERS, controller_classes
from tipguard.control.presets import (
    ABSOLUTE_MARGIN_KEYS,
    available_presets,
    find_preset,
    load_preset,
)
from tipguard.errors import ConfigError, ValidationError

REPO = Path(__file__).resolve().parent.parent


def test_one_preset_per_controller_and_all_load():
    shipped = sorted(p.stem for p in (REPO / "controllers").glob("*.toml"))
    assert set(CONTROLLERS) <= set(shipped)
    assert set(shipped) <= set(available_presets())
    for name in shipped:
        controller, cfg = load_preset(name)
        assert controller == (name if name in CONTROLLERS else "tof_mpc"), name
        _, cls = controller_classes(controller)
        assert isinstance(cfg, cls)
        assert dataclasses.is_dataclass(cfg)
        with pytest.raises(dataclasses.FrozenInstanceError):
            cfg.tof_min = (0.0,) * 4  # type: ignore[misc]


def test_the_robust_preset_is_tof_mpc_planning_the_lift_30_percent_heavier():
    """tof_mpc_robust.toml names its base and one key; it loads as tof_mpc with exactly
    that field changed, from the repo folder as from any other."""
    _, base = load_preset("tof_mpc")
    name, robust = load_preset("tof_mpc_robust")
    assert name == "tof_mpc"
    changed = {f.name for f in dataclasses.fields(base)
               if getattr(base, f.name) != getattr(robust, f.name)}
    assert changed == {"planned_lift_mass_error"}
    assert base.planned_lift_mass_error == 0.0 and robust.planned_lift_mass_error == 0.3


def test_a_base_is_read_first_and_the_preset_keys_replace_its_own(tmp_path):
    from tipguard.control.presets import preset_mapping, preset_text

    (tmp_path / "mid.toml").write_text('base = "tof_mpc"\nhorizon_nodes = 12\n'
                                      'tof_min = [900.0, 900.0, 900.0, 900.0]\n')
    leaf = tmp_path / "leaf.toml"
    leaf.write_text('base = "mid.toml"\ncontroller = "tof_mpc"\nhorizon_nodes = 14\n')
    name, cfg = load_preset(leaf)
    _, ref = load_preset("tof_mpc")
    assert name == "tof_mpc" and cfg.horizon.horizon_nodes == 14 and cfg.tof_min == (900.0,) * 4
    assert cfg.tof_opt == ref.tof_opt and cfg.cost.rho_deep == ref.cost.rho_deep
    path, data = preset_mapping(leaf)
    assert path == leaf and "base" not in data and data["horizon_nodes"] == 14
    # the self-contained text (a campaign snapshot) loads to the same config elsewhere
    flat = tmp_path / "elsewhere" / "leaf.toml"
    flat.parent.mkdir()
    flat.write_text(preset_text(leaf))
    assert not any(line.startswith("base") for line in flat.read_text().splitlines())
    assert load_preset(flat) == (name, cfg)
    # a tuned copy (tipguard tune) stands alone too
    from tipguard.experiments.engine import write_preset_with_overrides

    tuned = write_preset_with_overrides(leaf, {"horizon_nodes": 16}, tmp_path / "tune")
    assert load_preset(tuned) == (name, dataclasses.replace(cfg, horizon_nodes=16))
    # a preset without a base is carried as written (its comments too)
    assert preset_text("tof_mpc") == find_preset("tof_mpc").read_text()


def test_a_repeatable_preset_changes_only_the_solvers_clock(tmp_path):
    """``repeatable_text``: the tof_mpc presets get ``ITERATION_BUDGET`` and nothing else
    changes; a controller without those fields is carried as it is."""
    from tipguard.control.presets import ITERATION_BUDGET, preset_text, repeatable_text

    for name in ("tof_mpc", "tof_mpc_robust"):
        path = tmp_path / f"{name}.toml"
        path.write_text(repeatable_text(name))
        _, cfg = load_preset(path)
        _, ref = load_preset(name)
        values, ref_values = cfg.preset_values(), ref.preset_values()
        changed = {k for k, v in values.items() if v != ref_values[k]}
        assert changed == set(ITERATION_BUDGET)
        assert cfg.realtime.deadline_fraction == 0.0
        assert cfg.realtime.time_limit_ms == 1e4 and cfg.realtime.cold_time_limit_ms == 1e5
    for name in ("passthrough", "fa_scaling", "tof_gradient"):
        assert repeatable_text(name) == preset_text(name)


@pytest.mark.parametrize(("text", "fragment"), [
    ('base = "no_such_preset"', "no such preset"),
    ("base = 3", "a preset name"),
    ('base = "loop.toml"', "circular base"),
    ('base = "tof_mpc"\ncontroller = "fa_scaling"', "the controller of its base"),
    ('base = "tof_mpc"\nhorizon_secs = 1.0', "unknown key"),
    ('base = "tof_mpc"\nhorizon_nodes = 0', "horizon_nodes"),
])
def test_a_bad_base_names_the_file_and_the_field(tmp_path, text, fragment):
    p = tmp_path / "loop.toml"
    p.write_text(text + "\n")
    with pytest.raises(ConfigError) as exc:
        load_preset(p)
    assert str(p) in str(exc.value) and fragment in str(exc.value), str(exc.value)


def test_preset_keys_are_exactly_the_config_keys():
    import tomllib

    for name in CONTROLLERS:
        path = find_preset(name)
        data = tomllib.loads(path.read_text())
        data.pop("controller", None)
        _, cls = controller_classes(name)
        fields = set(cls.preset_keys())
        if data.get("margin_share", 0.0) > 0.0:  # the newton keys are derived, not written
            fields -= set(ABSOLUTE_MARGIN_KEYS)
        assert set(data) == fields, name


def write(tmp_path: Path, base: str, **changes) -> Path:
    text = find_preset(base).read_text().splitlines()
    out = []
    for line in text:
        key = line.split("=")[0].strip()
        if key in changes:
            continue
        out.append(line)
    for key, value in changes.items():
        out.append(f"{key} = {value}")
    p = tmp_path / f"{base}_edited.toml"
    p.write_text("\n".join(out) + "\n")
    return p


@pytest.mark.parametrize("base", sorted(CONTROLLERS))
def test_unknown_key_is_rejected(tmp_path, base):
    p = write(tmp_path, base, horizon_secs="1.0")
    with pytest.raises(ConfigError) as exc:
        load_preset(p)
    err = exc.value
    assert err.path == p and "horizon_secs" in err.field and err.value == 1.0
    assert str(p) in str(err) and "unknown key" in str(err)


@pytest.mark.parametrize(("base", "key", "value", "fragment"), [
    ("tof_mpc", "tof_min", "[-5.0, 1.0, 1.0, 1.0]", ">= 0"),
    ("tof_mpc", "tof_min", "[1.0, 1.0]", "4 numbers"),
    ("tof_mpc", "tof_opt", "[10.0, 10.0, 10.0, 10.0]", ">= tof_min"),
    ("tof_mpc", "horizon_nodes", "5", "horizon"),
    ("tof_mpc", "horizon_nodes", "10.5", "an integer"),
    ("tof_mpc", "solver", '"cplex"', "qpsolvers:<name>"),
    ("tof_mpc", "time_limit_ms", "0.0", "> 0"),
    ("tof_mpc", "selective", '"yes"', "true or false"),
    ("tof_mpc", "hold_decel", "[2.0, 0.1, 0.1]", "<= 1 m/s² (a_max)"),
    ("tof_mpc", "hold_decel", "[0.1, 0.1]", "3 numbers"),
    ("tof_mpc", "start_floor_fraction", "1.5", "<= 1"),
    ("tof_mpc", "deep_floor_fraction", "-0.1", ">= 0"),
    ("tof_mpc", "rho_deep", "10.0", ">= 30 1/kN (rho_slack)"),
    ("tof_gradient", "preview_time", "-1.0", ">= 0"),
    ("itom_gradient", "itom_opt", "10.0", ">= itom_min"),
    ("fa_scaling", "beta_hat_warn", "0.1", "> beta_hat_stop"),
    ("passthrough", "v_max", "[1.0, 0.0, 1.0]", "> 0"),
    ("passthrough", "stale_periods", "0", ">= 1"),
])
def test_bad_value_is_rejected(tmp_path, base, key, value, fragment):
    newtons = {"margin_share": "0.0"} if key in ABSOLUTE_MARGIN_KEYS else {}
    p = write(tmp_path, base, **newtons, **{key: value})
    with pytest.raises(ConfigError) as exc:
        load_preset(p)
    err = exc.value
    assert isinstance(err, ValidationError) and isinstance(err, ValueError)
    assert err.path == p and key in err.field
    assert fragment in err.allowed, err.allowed
    assert str(p) in str(err)


def test_controller_selector(tmp_path):
    p = write(tmp_path, "passthrough", controller='"nonsense"')
    with pytest.raises(ConfigError, match="controller"):
        load_preset(p)
    p2 = tmp_path / "my_tuning.toml"
    p2.write_text(find_preset("tof_gradient").read_text())
    name, _ = load_preset(p2)
    assert name == "tof_gradient"


def test_missing_preset_names_the_choices():
    with pytest.raises(ConfigError) as exc:
        find_preset("no_such_preset")
    assert "tof_mpc" in exc.value.allowed


def test_invalid_toml(tmp_path):
    p = tmp_path / "broken.toml"
    p.write_text("tof_min = [1.0, \n")
    with pytest.raises(ConfigError, match="TOML"):
        load_preset(p)


def test_tof_mpc_keys_are_routed_to_their_sections_and_back():
    """A flat preset key lands in its section (and overrides a section given whole);
    ``preset_values`` is the flat table again; an unknown key names itself."""
    from tipguard.control.mpc.config import RealTimePolicy, TofMpcConfig

    _, cfg = load_preset("tof_mpc")
    again = TofMpcConfig(**cfg.preset_values())
    assert again == cfg
    mixed = TofMpcConfig(realtime=RealTimePolicy(time_limit_ms=3.0), deadline_fraction=0.5)
    assert mixed.realtime == RealTimePolicy(time_limit_ms=3.0, deadline_fraction=0.5)
    with pytest.raises(ValidationError) as exc:
        TofMpcConfig(horizon_node=10)
    assert "horizon_node" in str(exc.value) and "horizon_nodes" in str(exc.value)
    with pytest.raises(ValidationError) as exc:
        TofMpcConfig(node_dt=0.01)  # a horizon of 0.1 s
    assert "horizon_nodes" in str(exc.value)


def test_per_joint_weights_take_the_arms_joint_count():
    """w_arm: one number for every joint, or one per joint of the arm the controller is
    built for; another count of unequal values is an error naming the key and the arm's
    joint count."""
    from tipguard.control.base import ControllerContext
    from tipguard.control.mpc import TofMpc, TofMpcConfig
    from tipguard.control.testing import PointMassArm
    from tipguard.physics.machine import Machine

    arm = PointMassArm()
    context = ControllerContext(Machine.table1(), arm, 0.01)
    one = TofMpc(TofMpcConfig(w_arm=7.0), context)
    assert np.array_equal(one.w_v[3:], np.full(arm.nq, 7.0))
    with pytest.raises(ValidationError) as exc:
        TofMpc(TofMpcConfig(w_arm=tuple(float(k) for k in range(arm.nq + 1))), context)
    assert "w_arm" in str(exc.value) and f"{arm.nq} values" in str(exc.value)
