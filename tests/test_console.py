"""What the commands print, against what they printed before the tables moved out of
the command line (``zerodyn poles`` and ``zerodyn simulate --controller rigid`` of the
paper's arm at commit 64ccc43, their JSON cut to the keys the tables read)."""

from zerodyn.reporting import console

#: ``zerodyn poles --json`` of the paper's arm (the keys its table reads).
POLES = {
    "poles_at_t0": {"real": [-8.04638123325432e-29, 2.4199092307453675e-15,
                             2.4199092307453675e-15, -8.04638123325432e-29],
                    "imag": [-200.72973629424817, -160.38165106437896,
                             160.38165106437896, 200.72973629424817]},
    "frequencies_rad_s_at_t0": [160.38165106437896, 200.72973629424817],
    "frequency_ranges_rad_s": [[159.3672156315513, 160.38165106437896],
                               [200.72973629424814, 200.89408204128014]],
    "max_real_part": 0.011529647635835971, "ftle_per_s": 1.0673388766146985e-06,
    "transition_max_norm": 1.0367926713932476,
    "sampled_max_real_part_by_period": {"0.0005": 0.7710953686626977,
                                        "0.001": 1.5741502306316741,
                                        "0.002": 3.2555250919967254},
    "verdict": "marginal", "frozen_verdict": "marginal", "sampled_verdict": "unstable",
    "sampling_period_s": 0.002, "growth_threshold_per_s": 0.025,
    "stiffness_model": "decoupled", "damping_ratio": 0.0, "damping_in": "plant"}

POLES_TABLE = """\
zerodyn poles: zero dynamics of eq (34) along the task (decoupled stiffness, damping ratio 0 in plant)
  frozen-time poles at t = 0: ±160.382i, ±200.730i (real parts 1/s, imaginary parts rad/s)
  frequency |Im p| of each pair at t = 0 (rad/s; pairs ranked by frequency, a real pair counting as 0): 160.382, 200.730
    range along the task: 159.367 .. 160.382 rad/s
    range along the task: 200.730 .. 200.894 rad/s
  largest frozen-time real part : +1.1530e-02 1/s
  FTLE of the transition matrix : +1.0673e-06 1/s (max ||Phi|| = 1.04)
  sampled-data (T = 0.5 ms) largest real part: +7.7110e-01 1/s
  sampled-data (T = 1 ms) largest real part: +1.5742e+00 1/s
  sampled-data (T = 2 ms) largest real part: +3.2555e+00 1/s
  verdict (transition matrix, eq 34): marginal; frozen-time poles: marginal; sampled at 2 ms: unstable (threshold ±0.025 1/s)"""  # noqa: E501

#: ``zerodyn simulate --controller rigid --json`` of the paper's arm.
RIGID = {
    "controller": "rigid", "force_rate": "none", "sampling_period_s": 0.002,
    "max_position_error_m": 0.0927144055389415, "max_force_error_n": 960.1913301388518,
    "rms_position_error_m": 0.016951704786598496, "rms_force_error_n": 53.430271117488815,
    "completed": False, "t_end_s": 0.708,
    "diverged_reason": "contact lost at t = 0.384 s, then diverged in the sample "
    "[0.708, 0.71] s (data kept up to 0.708 s): an elastic deflection reached 0.5 m "
    "(> half a link length)", "contact_lost_s": 0.384, "wall_time_s": 0.0134520389999}

RIGID_TABLE = """\
zerodyn simulate: rigid controller, T = 2 ms, force rate none
  completed           : no, stopped at t = 0.7080 s
  reason              : contact lost at t = 0.384 s, then diverged in the sample [0.708, 0.71] s (data kept up to 0.708 s): an elastic deflection reached 0.5 m (> half a link length)
  max |position error|: 0.0927 m (rms 0.017)
  max |force error|   : 960 N (rms 53.4)
  contact lost        : at t = 0.384 s
  wall time           : 0.01 s"""  # noqa: E501


def test_the_poles_table_is_the_one_printed_before_the_registry():
    assert "\n".join(console.poles_lines(POLES)) == POLES_TABLE


def test_the_simulate_table_of_a_stopped_run():
    assert "\n".join(console.simulate_lines(RIGID)) == RIGID_TABLE


def test_the_sweep_summary_prints_each_mapped_verdict_by_its_label():
    d = {"parameters": [{"name": "Im2", "values": [1e-5, 1e-4, 1e-3], "scale": "log"}],
         "n_cases": 3, "backend": "serial", "n_computed": 3, "n_skipped": 0,
         "n_unfinished": 0, "n_ok": 3, "n_failed": 0, "settings": {"simulate": False},
         "n_diverged": 1, "verdict_counts": {"verdict": {"unstable": 1, "marginal": 2},
                                             "frozen_verdict": {"unstable": 3},
                                             "sampled_verdict": {"unstable": 3}},
         "failed": [], "n_warned": 0, "stopped": None, "unfinished": [], "table": None,
         "plots": [], "plot_error": None, "wall_time_s": 1.94}
    assert console.sweep_lines(d) == [
        "zerodyn sweep: 3 cases over Im2 (3 log); serial",
        "  computed 3, resumed 0, unfinished 0",
        "  ok 3, failed 0 (ok: the case was computed; its results follow)",
        "  diverged       : 1 (unstable verdict or stopped simulation)",
        "  verdict        : marginal 2, unstable 1",
        "  sampled verdict: unstable 3",
        "  wall time: 1.9 s"]
