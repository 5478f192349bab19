"""bench planner: interleaving the optimizers' decisions changes when they are timed, not what they decide."""

from pathlib import Path

from swarm_mission.bench.planner_bench import run, run_interleaved

CASE2 = Path(__file__).resolve().parents[2] / "configs" / "case2.toml"
SMALL = dict(samples=40, peers=3, decisions=3, seed=1, config_path=CASE2, gap=False)


def test_interleaved_optimizers_take_the_decisions_each_takes_alone():
    together = run_interleaved(["global", "algorithm1", "robust"], **SMALL)
    assert [r["optimizer"] for r in together] == ["global", "algorithm1", "robust"]
    for result in together:
        alone = run(optimizer=result["optimizer"], **SMALL)
        assert result["waypoints"] == alone["waypoints"], result["optimizer"]
        assert result["decisions"] == alone["decisions"] == 3
        assert result["length_scale"] == alone["length_scale"]
    # the problem is one: global's decisions differ from line 8's somewhere, or the check above means nothing
    assert together[0]["waypoints"] != together[1]["waypoints"]
