"""Shards of a batch (stereo_cli.runs.shards) and the manifests it keeps
(stereo_cli.runs.manifest)."""
import os
import subprocess
import sys

import pytest

from stereo_cli.errors import InputError
from stereo_cli.runs.manifest import Record, append_record, failed_pairs, read_records
from stereo_cli.runs.shards import Shard, parse_shard, shard_of


def test_shard_of_is_the_sha1_of_the_key():
    # `echo -n a/desk | sha1sum` = 89f66a3256db1953...: its first 8 bytes end in 0x3,
    # so mod 8 it is 3 and the pair is shard 4 of 8; training/000000_10 = 61f74a6b38f69920...
    # ends in 0x0: shard 1 of 8.
    assert shard_of("a/desk", 8) == 4
    assert shard_of("training/000000_10", 8) == 1
    assert shard_of("anything", 1) == 1


def test_shards_do_not_depend_on_the_interpreter_hash_seed():
    code = ("from stereo_cli.runs.shards import shard_of; "
            "print([shard_of(f'k{i}', 7) for i in range(50)])")
    runs = {subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                           env={**os.environ, "PYTHONHASHSEED": seed}).stdout for seed in "12"}
    assert len(runs) == 1 and runs.pop().startswith("[")


def test_every_key_in_exactly_one_shard_and_shards_are_even():
    keys = [f"drive_{i // 100:02d}/image_2/{i:06d}" for i in range(2000)]
    shards = [Shard(k, 4) for k in range(1, 5)]
    for key in keys:
        assert sum(shard.holds(key) for shard in shards) == 1
    sizes = [sum(shard.holds(key) for key in keys) for shard in shards]
    assert all(420 <= size <= 580 for size in sizes), sizes  # 500 each, binomial sd ~19


@pytest.mark.parametrize("text, environ, expected", [
    ("3/8", {}, Shard(3, 8)),
    (" 1/1 ", {}, Shard(1, 1)),
    ("slurm", {"SLURM_ARRAY_TASK_ID": "0", "SLURM_ARRAY_TASK_MIN": "0",
               "SLURM_ARRAY_TASK_COUNT": "4"}, Shard(1, 4)),  # --array=0-3
    ("slurm", {"SLURM_ARRAY_TASK_ID": "4", "SLURM_ARRAY_TASK_MIN": "1",
               "SLURM_ARRAY_TASK_COUNT": "4"}, Shard(4, 4)),  # --array=1-4
    ("slurm", {"SLURM_ARRAY_TASK_ID": "14", "SLURM_ARRAY_TASK_MIN": "10",
               "SLURM_ARRAY_TASK_STEP": "2", "SLURM_ARRAY_TASK_COUNT": "3"},
     Shard(3, 3)),  # --array=10-14:2 is 10, 12, 14
    ("k8s/5", {"JOB_COMPLETION_INDEX": "0"}, Shard(1, 5)),
    ("k8s/5", {"JOB_COMPLETION_INDEX": "4"}, Shard(5, 5)),
])
def test_parse_shard(text, environ, expected):
    assert parse_shard(text, environ) == expected


@pytest.mark.parametrize("text, environ, message", [
    ("0/4", {}, "1 <= K <= N"),
    ("5/4", {}, "1 <= K <= N"),
    ("1/0", {}, "1 <= K <= N"),
    ("a/4", {}, "K is 'a'"),
    ("3", {}, "give K/N, slurm or k8s/N"),
    ("slurm", {}, "shard: SLURM_ARRAY_TASK_ID is None"),
    ("slurm", {"SLURM_ARRAY_TASK_ID": "3", "SLURM_ARRAY_TASK_MIN": "0",
               "SLURM_ARRAY_TASK_STEP": "2", "SLURM_ARRAY_TASK_COUNT": "4"}, "grid"),
    ("k8s/4", {}, "JOB_COMPLETION_INDEX"),
    ("k8s/4", {"JOB_COMPLETION_INDEX": "4"}, "1 <= K <= N"),
])
def test_bad_shards_are_one_clear_error(text, environ, message):
    with pytest.raises(InputError, match=message):
        parse_shard(text, environ)


def test_manifest_newest_record_of_a_pair_wins_across_files(tmp_path):
    first, second = tmp_path / "manifest-1-of-2.jsonl", tmp_path / "manifest.jsonl"
    append_record(first, Record("a", "a.png", "failed", 0.1, "bad", finished=10.0))
    append_record(first, Record("b", "b.png", "failed", 0.1, "bad", finished=11.0))
    append_record(second, Record("a", "a.png", "written", 0.2, finished=12.0))
    append_record(second, Record("c", "c.png", "written", 0.2, finished=9.0))
    append_record(first, Record("c", "c.png", "failed", 0.3, "disk", finished=13.0))
    with open(first, "a") as cut_short:  # a run killed in the middle of a line
        cut_short.write('{"pair": "d", "status": "fai')
    assert failed_pairs(tmp_path) == {"b", "c"}
    assert [r.pair for r in read_records(tmp_path)] == ["c", "a", "b", "a", "c"]


def test_manifest_lines_get_the_umask_and_a_finish_time(tmp_path):
    previous = os.umask(0o027)
    try:
        append_record(tmp_path / "manifest.jsonl", Record("a", "a.png", "written", 0.5))
    finally:
        os.umask(previous)
    assert (tmp_path / "manifest.jsonl").stat().st_mode & 0o777 == 0o640
    (record,) = read_records(tmp_path)
    assert record.finished > 1.7e9 and record.seconds == 0.5 and record.error is None


def test_slurm_defaults_and_grids_that_start_off_zero():
    # no SLURM_ARRAY_TASK_MIN or _STEP (older SLURM): the array starts at 0, step 1
    assert parse_shard("slurm", {"SLURM_ARRAY_TASK_ID": "2", "SLURM_ARRAY_TASK_COUNT": "3"}) \
        == Shard(3, 3)
    # --array=1-7:3 is 1, 4, 7: task 4 is the second
    assert parse_shard("slurm", {"SLURM_ARRAY_TASK_ID": "4", "SLURM_ARRAY_TASK_MIN": "1",
                                 "SLURM_ARRAY_TASK_STEP": "3",
                                 "SLURM_ARRAY_TASK_COUNT": "3"}) == Shard(2, 3)


@pytest.mark.parametrize("environ, named", [
    ({"SLURM_ARRAY_TASK_ID": "1", "SLURM_ARRAY_TASK_COUNT": "x"}, "SLURM_ARRAY_TASK_COUNT"),
    ({"SLURM_ARRAY_TASK_ID": "1", "SLURM_ARRAY_TASK_MIN": "a", "SLURM_ARRAY_TASK_COUNT": "2"},
     "SLURM_ARRAY_TASK_MIN"),
    ({"SLURM_ARRAY_TASK_ID": "1", "SLURM_ARRAY_TASK_STEP": "b", "SLURM_ARRAY_TASK_COUNT": "2"},
     "SLURM_ARRAY_TASK_STEP"),
])
def test_a_bad_slurm_variable_is_named(environ, named):
    with pytest.raises(InputError, match=f"{named} is "):
        parse_shard("slurm", environ)


def test_bad_k_n_name_the_part_that_is_wrong():
    with pytest.raises(InputError, match="N is 'x'"):
        parse_shard("1/x")
    with pytest.raises(InputError, match="JOB_COMPLETION_INDEX is 'a'"):
        parse_shard("k8s/3", {"JOB_COMPLETION_INDEX": "a"})


def test_manifest_folders_are_made_and_bad_lines_in_the_middle_are_passed_over(tmp_path):
    path = tmp_path / "not" / "yet" / "manifest.jsonl"
    append_record(path, Record("a", "a.png", "failed", 0.1, "bad", finished=1.0))
    with open(path, "a") as handle:
        handle.write("not json at all\n")
    append_record(path, Record("b", "b.png", "failed", 0.1, "bad", finished=2.0))
    assert [r.pair for r in read_records(path.parent)] == ["a", "b"]
    previous = os.umask(0o002)
    try:
        append_record(tmp_path / "m2" / "manifest.jsonl", Record("c", "c.png", "written", 0.1))
    finally:
        os.umask(previous)
    assert (tmp_path / "m2" / "manifest.jsonl").stat().st_mode & 0o777 == 0o664
