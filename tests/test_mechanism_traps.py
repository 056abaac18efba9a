"""The loader's traps: a URDF or description that Drake parses into something this project
cannot use is refused before any kinematics runs, with one line naming the element and the fix.

The trap robots are the packaged five-bar edited as text, one trap each (tests/robots.py). The
mobility analysis behind two of them (a joint no closure determines; more actuators than DoF)
and the loop closing it rests on are tested on the packaged mechanisms, where the answers are
known, and on the traps.
"""

from __future__ import annotations

import re
import warnings

import numpy as np
import pytest

import robots
from drake_rbfn import load_mechanism
from drake_rbfn.mechanisms.assembly import Closures, close_loops, mobility
from drake_rbfn.mechanisms.description import load_description, mechanism_names
from drake_rbfn.mechanisms.mechanism import reference_configuration
from drake_rbfn.mechanisms.structure import inertia_warnings, least_density
from drake_rbfn.mechanisms.urdf import make_open_chain_plant, read_loop_closures


@pytest.fixture(scope="module")
def trap_paths(tmp_path_factory):
    folder = tmp_path_factory.mktemp("robots")
    return {name: robots.write_robot(folder, name, *make()) for name, make in robots.TRAPS.items()}


def _mobility(path):
    """The mobility analysis of a description at its reference (4 random configurations)."""
    description, _ = load_description(path)
    urdf = path.with_suffix(".urdf")
    plant = make_open_chain_plant(urdf.read_text())
    q = reference_configuration(plant, description.reference_positions, "", "")
    return mobility(Closures(plant, read_loop_closures(urdf)), description.active_joints, q)


@pytest.mark.parametrize("trap", sorted(robots.LOADER_ERRORS))
def test_the_loader_names_the_trap_and_the_fix(trap, trap_paths):
    with pytest.raises(ValueError) as error:
        load_mechanism(trap_paths[trap])
    message = str(error.value)
    assert "\n" not in message
    assert message.startswith(f"{trap}.yaml: ")
    assert re.search(robots.LOADER_ERRORS[trap], message), message


@pytest.mark.parametrize("name", mechanism_names())
def test_packaged_mechanisms_load_without_a_warning(name):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        load_mechanism(name)


def test_undetermined_joints_from_the_null_space(trap_paths):
    """The loop marker's hinge is the only joint that moves with the actuators locked (no
    closure sees it); in the split link the four-bar p1-E-h2-p2 moves as one."""
    for trap, free, fix in (("loop_marker_hinge", ("m1",), ("m1",)),
                            ("split_distal_link", ("p1", "h2", "p2"), ("h2",))):
        m = _mobility(trap_paths[trap])
        assert (m.dof, m.num_active, m.locked_motions) == (3, 2, 1)
        assert m.undetermined == free and m.to_fix == fix
        assert m.configurations == 5  # the reference and 4 random closed configurations


def test_a_singular_reference_is_not_taken_for_a_structural_one(trap_paths):
    """Both elbows at one point, the distal links on each other: dH/dv_p loses rank at the
    reference only. The random closed configurations show the generic rank, so the loader
    keeps the kinematics' own message (the start is at a type II singularity)."""
    m = _mobility(trap_paths["singular_reference"])
    assert m.locked_motions == 0 and m.dof == 2
    with pytest.raises(ValueError, match="forward kinematics start q = .* is at a type II "
                       "singularity"):
        load_mechanism(trap_paths["singular_reference"])


def test_mobility_of_the_packaged_mechanisms():
    """nv - rank(dH/dv): the five-bar 4 - 2 (one planar ball constraint: its z row is 0), the
    3-RRR 7 - 4 (two), the Delta 13 - 10 (four ball constraints, two per wrist hinge, five
    independent rows of six each)."""
    expected = {"fivebar": (4, 2), "three_rrr": (7, 4), "delta": (13, 10)}
    for name, (nv, rank) in expected.items():
        mech = load_mechanism(name)
        m = mobility(Closures(mech.plant, mech.loop_closures), mech.active_joints,
                     mech.numeric_kinematics.reference_positions)
        assert (m.num_velocities, m.rank, m.passive_rank) == (nv, rank, rank)


# ------------------------------------------------------------------------ closing loops
@pytest.mark.parametrize(("name", "gap_m", "atol"),
                         [("fivebar", 0.59, 1e-11), ("delta", 0.97, 1e-9)])
def test_close_loops_from_the_passive_zeros_keeps_the_assembly_mode(name, gap_m, atol):
    """The active joints at the reference's angles, every passive one at 0: the five-bar with
    both elbows straight (the rod tips 0.59 m apart), the Delta with its elbows and wrists at
    0 (every closure 0.97 m open). The homotopy lands on the reference's mode, closed to the
    tolerance (1e-12 m), so within ~1e-12 m / s_min(dH/dv_p) of the reference's passive angles
    (s_min 0.1 m on the five-bar, 0.036 m on the Delta; asserted 1e-11 and 1e-9 rad; measured
    5e-14 and 2e-15 rad)."""
    mech = load_mechanism(name)
    k = mech.numeric_kinematics
    q0 = k.reference_positions.copy()
    q0[k.passive_q_index] = 0.0
    closures = Closures(mech.plant, mech.loop_closures)
    assert closures.gaps(q0).max() == pytest.approx(gap_m, abs=0.01)
    result = close_loops(closures, q0, k.passive_v_index)
    assert result.closed and np.abs(closures.residual(result.q)).max() <= 1e-12
    np.testing.assert_allclose(result.q, k.reference_positions, atol=atol)


def test_close_loops_fails_where_newton_has_no_direction():
    """All joints at 0: the distal links parallel, their tips 0.132 m apart along them, so
    dH/dv_p has no component along the gap; the result says how open it stayed."""
    mech = load_mechanism("fivebar")
    closures = Closures(mech.plant, mech.loop_closures)
    result = close_loops(closures, np.zeros(4), mech.numeric_kinematics.passive_v_index)
    assert not result.closed
    np.testing.assert_allclose(result.gaps_m, [0.132], atol=1e-12)




def test_active_joints_in_another_order_than_the_transmissions_track(trap_paths):
    """active_joints [a2, a1] against the URDF's transmissions a1, a2: the torques reach the
    right joints (the closed form, written for chain 1 = the first active joint, does not fit
    this order: one warning line, the general path), and a short CTC run is the shipped
    five-bar's with q_a's columns swapped (to Newton's and the closed form's round-off)."""
    from drake_rbfn import load_scenario, simulate

    with pytest.warns(UserWarning, match="closed_form 'fivebar' does not describe"):
        swapped = load_mechanism(trap_paths["swapped_actuators"])
    assert swapped.active_joints == ("a2", "a1") and swapped.closed_form is None
    runs = {}
    for key, mechanism in (("swapped", trap_paths["swapped_actuators"]), ("shipped", "fivebar")):
        s = load_scenario("circle_ctc")
        s.duration_s, s.metric_window_start_s = 0.2, 0.1
        s.mechanism = str(mechanism)
        if key == "swapped":
            s.controller.Kp, s.controller.Kv = s.controller.Kp[::-1], s.controller.Kv[::-1]
            s.plant.disturbance.magnitude_Nm = s.plant.disturbance.magnitude_Nm[::-1]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            runs[key] = simulate(s)
    np.testing.assert_allclose(runs["swapped"].q_a[:, ::-1], runs["shipped"].q_a,
                               rtol=0, atol=1e-9)
    np.testing.assert_allclose(runs["swapped"].p, runs["shipped"].p, rtol=0, atol=1e-10)


# ------------------------------------------------------------- masses and inertias off scale
def _bars(specs) -> str:
    """A serial chain of revolute bars from the world, one per ``(name, mass kg, principal
    moments kg m^2)``: a robot only for the inertia checks (no loop)."""
    links, joints, parent = [], [], "world"
    for name, mass, (ixx, iyy, izz) in specs:
        links.append(f'<link name="{name}"><inertial><mass value="{mass!r}"/><inertia '
                     f'ixx="{ixx!r}" ixy="0" ixz="0" iyy="{iyy!r}" iyz="0" izz="{izz!r}"/>'
                     "</inertial></link>")
        joints.append(f'<joint name="j_{name}" type="continuous"><parent link="{parent}"/>'
                      f'<child link="{name}"/><origin xyz="0.1 0 0"/><axis xyz="0 0 1"/>'
                      "</joint>")
        parent = name
    return '<robot name="bars"><link name="world"/>' + "".join(links + joints) + "</robot>"


BAR = (1.0, (1e-4, 1 / 12, 1 / 12))  # 1 kg, 1 m long: k = 0.29 m RMS, least density 4.6 kg/m^3


def _flagged(specs) -> dict[str, str]:
    plant = make_open_chain_plant(_bars(specs))
    return {p.element: p.text for p in inertia_warnings(plant)}


def test_least_density_is_a_uniform_ball_s_own():
    """A uniform ball (I = 2/5 m r^2 about each axis) is the densest arrangement of its polar
    moment: the bound is its density (to round-off); a bar of the same mass is far below."""
    for mass, radius in ((1.0, 0.05), (4.1e-3, 0.005), (2e3, 0.3)):
        moments = [0.4 * mass * radius**2] * 3
        density = mass / (4 / 3 * np.pi * radius**3)
        assert least_density(mass, moments) == pytest.approx(density, rel=1e-12)
    assert least_density(BAR[0], BAR[1]) == pytest.approx(4.608, abs=1e-3)
    assert least_density(1.0, [0.0, 0.0, 0.0]) == np.inf


@pytest.mark.parametrize(("factor", "flagged"), [(800.0, False), (1250.0, True)])
def test_a_body_orders_of_magnitude_heavier_than_the_rest_is_a_warning(factor, flagged):
    """Four 1 kg bars and one of ``factor`` x the mass and inertia (its density bound
    ``factor`` x 4.6 kg/m^3, within any material's): a warning past OUTLIER_RATIO = 1e3
    times the others' median, naming the body, its mass and theirs; none below."""
    heavy = ("heavy", factor * BAR[0], tuple(factor * i for i in BAR[1]))
    found = _flagged([("b1", *BAR), ("b2", *BAR), heavy, ("b3", *BAR), ("b4", *BAR)])
    assert (found != {}) == flagged, found
    if flagged:
        (text,) = found.values()
        assert list(found) == ["link heavy"]
        assert text.startswith(f"mass {factor:.3g} kg, {factor:.2g} times the median of the "
                               "other 4 bodies' (1 kg): a CAD export's unit or placeholder")


@pytest.mark.parametrize(("factor", "flagged"), [(800.0, False), (1250.0, True)])
def test_an_inertia_orders_of_magnitude_off_the_rest_is_a_warning(factor, flagged):
    """A bar of the others' mass with ``factor`` x their inertia (1 m -> 28-35 m: a unit
    slip): flagged past OUTLIER_RATIO x the median of the others' largest moment."""
    big = ("big", BAR[0], tuple(factor * i for i in BAR[1]))
    found = _flagged([("b1", *BAR), ("b2", *BAR), big, ("b3", *BAR)])
    assert (found != {}) == flagged, found
    if flagged:
        assert found["link big"].startswith(
            f"largest principal moment of inertia {factor / 12:.3g} kg m^2, {factor:.2g} times "
            "the median of the other 3 bodies' (0.0833 kg m^2)")


@pytest.mark.parametrize(("radius_m", "flagged"), [(0.014, False), (0.0125, True)])
def test_an_inertia_too_small_for_its_mass_is_denser_than_any_material(radius_m, flagged):
    """Four bars and a 1 kg ball of ``radius_m``'s inertia (the others' mass, so no outlier):
    its density bound is the ball's, 8.7e4 kg/m^3 at 14 mm and 1.22e5 at 12.5 mm, either
    side of DENSITY_LIMIT_KG_M3 = 1e5; a point mass (no inertia) is taken as meant."""
    ball = ("ball", 1.0, (0.4 * radius_m**2,) * 3)
    found = _flagged([("b1", *BAR), ("b2", *BAR), ball, ("b3", *BAR), ("b4", *BAR)])
    assert (found != {}) == flagged, found
    if flagged:
        assert re.match(r"mass 1 kg within 0\.00968 m RMS of its COM \(its inertia\), so at "
                        r"least 1\.2e\+05 kg/m\^3 somewhere: denser than any material \(osmium "
                        r"22590 kg/m\^3\)", found["link ball"]), found
    point = ("point", 1.0, (0.0, 0.0, 0.0))
    assert _flagged([("b1", *BAR), ("b2", *BAR), point]) == {}
