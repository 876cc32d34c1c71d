"""mjexo bench's estimator: the batch figures of a round are measured together, slice by slice."""

from mjexo import bench


def test_slices_cover_the_ticks_on_agent_step_bounds():
    assert bench._slices(2000, 10) == [(k, k + 200) for k in range(0, 2000, 200)]
    assert bench._slices(50, 10) == [(k, k + 10) for k in range(0, 50, 10)]
    assert bench._slices(55, 10)[-1] == (50, 55)  # the last slice ends at the last tick


class _Recorder:
    def __init__(self, name, log):
        self.name, self.log = name, log

    def setup(self, pool):
        self.log.append(("setup", self.name))
        return 0.5

    def prepare(self, k0, k1):
        self.log.append(("prepare", self.name))

    def run(self, k0, k1):
        self.log.append((self.name, k0, k1))

    def close(self):
        self.log.append(("close", self.name))


def test_interleaved_rounds_take_turns_in_a_rotating_order():
    """Every runner is set up first, runs every slice in order, the first of each slice rotating
    (no runner always meets the machine's state after the same neighbour), then is closed."""
    log: list = []
    runners = {n: _Recorder(n, log) for n in ("a", "b", "c")}
    out = bench._interleaved(runners, bench._slices(60, 10), pool=None)
    assert log[:3] == [("setup", "a"), ("setup", "b"), ("setup", "c")]
    runs = [x for x in log if x[0] in runners]
    assert [r[0] for r in runs[:9]] == ["a", "b", "c", "b", "c", "a", "c", "a", "b"]
    for n in runners:
        assert [(k0, k1) for name, k0, k1 in runs if name == n] == bench._slices(60, 10)
    assert log[-3:] == [("close", "a"), ("close", "b"), ("close", "c")]
    assert out["a_setup"] == 0.5 and set(out) == {"a", "b", "c", "a_setup", "b_setup", "c_setup"}
