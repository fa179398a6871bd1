"""benchmarks/gail_discriminator.py: the discriminator's accuracies and the GAIL reward read back from a GAIL
cell's TensorBoard log at fixed env steps (issue 30)."""

import pytest

import gail_discriminator as gd  # benchmarks/ (pytest's pythonpath has it)
from runner import experiments
from runner.dispatch import cell_workdir


def test_checkpoints_take_each_tags_value_logged_nearest_and_the_reward_a_step():
    series = {gd.TAGS["disc_acc_expert"]: {90: 0.5, 210: 1.0, 390: 0.9},
              gd.TAGS["disc_acc_gen"]: {100: 0.1, 310: 0.2},
              gd.TAGS["gail_return"]: {100: 50.0, 300: 8.0},
              gd.TAGS["episode_length"]: {100: 100.0, 300: 1000.0}}
    rows = gd.at_checkpoints(series, 200)
    assert [r["env_steps"] for r in rows] == [200, 400]
    assert rows[0]["disc_acc_expert"] == 1.0 and rows[1]["disc_acc_expert"] == 0.9
    assert rows[0]["disc_acc_gen"] == 0.1 and rows[1]["disc_acc_gen"] == 0.2
    assert rows[1]["gail_reward_per_step"] == pytest.approx(8.0 / 1000)
    assert rows[0]["true_return"] == ""  # a tag never logged stays empty
    assert gd.at_checkpoints({tag: {} for tag in gd.TAGS.values()}, 200) == []


def test_a_resumed_cells_event_files_are_read_as_one_log_and_reported(tmp_path, write_events):
    cell = next(c for c in experiments.get("gail_goal").grid() if c.method == "gail")
    tb = cell_workdir(tmp_path, cell, "p") / "tb" / "gail"
    # a cell reopened after each chunk writes one file a chunk
    write_events(tb / "a", {gd.TAGS["disc_acc_gen"]: [(100, 0.25)], gd.TAGS["gail_return"]: [(100, 30.0)],
                             gd.TAGS["episode_length"]: [(100, 60.0)]})
    write_events(tb / "b", {gd.TAGS["disc_acc_gen"]: [(300, 0.75)]})
    series = gd.read_scalars(tb.parent)
    assert series[gd.TAGS["disc_acc_gen"]] == {100: 0.25, 300: 0.75}
    found = gd.rows(["gail_goal"], 200, "p", tmp_path)
    assert [(r["seed"], r["env_steps"], r["disc_acc_gen"]) for r in found] == [(cell.seed, 200, 0.25),
                                                                             (cell.seed, 400, 0.75)]
    assert found[0]["variant"] == experiments.get("gail_goal").variant(cell)
    assert found[0]["gail_reward_per_step"] == pytest.approx(0.5)


def test_an_unknown_experiment_is_one_line_naming_it(capsys):
    with pytest.raises(SystemExit) as exit_info:
        gd.main(["--experiment", "nosuch"])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err.startswith("gail_discriminator.py: error: --experiment nosuch: no such experiment; known: ")


def test_a_checkpoint_far_from_every_logged_step_is_left_out_not_filled_from_a_later_step():
    # a cell resumed on a fresh machine from repository state at 950k: its log here starts there
    series = {gd.TAGS["disc_acc_gen"]: {960: 0.3, 1190: 0.4}, gd.TAGS["gail_return"]: {960: 5.0}}
    rows = gd.at_checkpoints(series, 200)
    assert [r["env_steps"] for r in rows] == [1000, 1200]
    assert rows[0]["disc_acc_gen"] == 0.3 and rows[0]["gail_return"] == 5.0
    assert rows[1]["disc_acc_gen"] == 0.4 and rows[1]["gail_return"] == ""  # 960 is 240 from 1200


def test_rows_read_on_an_earlier_machine_are_kept_and_the_same_checkpoint_read_here_replaces_its_row():
    def row(variant, seed, steps, gen, package="p"):
        return {"experiment": "gail_goal", "variant": variant, "seed": seed, "env_steps": steps,
                "disc_acc_gen": gen, "package": package}

    # as read back from the CSV: every value a string
    kept = [{k: str(v) for k, v in row("base", 0, 200, 0.1).items()},
            {k: str(v) for k, v in row("no-termination", 0, 200, 0.9).items()},
            {k: str(v) for k, v in row("base", 0, 1000, 0.2).items()}]
    found = [row("base", 0, 1000, 0.5), row("base", 0, 1200, 0.6)]
    merged = gd.merge(kept, found)
    assert [(r["variant"], int(r["env_steps"]), float(r["disc_acc_gen"])) for r in merged] == [
        ("base", 200, 0.1), ("base", 1000, 0.5), ("base", 1200, 0.6), ("no-termination", 200, 0.9)]
    assert list(merged[0]) == list(gd.COLUMNS)
