"""argparse types: integers in range pass, anything else is refused with one line."""

import argparse

import pytest

from training.arguments import MAX_N_CONTROL, n_control_int, positive_int, seed_int


@pytest.mark.parametrize(
    ("parse", "text", "value"),
    [
        (positive_int, "1", 1),
        (positive_int, " 42 ", 42),
        (positive_int, "+7", 7),
        (positive_int, "10000000000000000000000", 10**22),
        (seed_int, "0", 0),
        (seed_int, "2025", 2025),
        (n_control_int, "4", 4),
        (n_control_int, str(MAX_N_CONTROL), MAX_N_CONTROL),
    ],
)
def test_values_in_range_are_returned_as_int(parse, text, value):
    out = parse(text)
    assert out == value and type(out) is int


@pytest.mark.parametrize(
    ("parse", "text", "message"),
    [
        (positive_int, "0", "must be positive, got 0"),
        (positive_int, "-3", "must be positive, got -3"),
        (positive_int, "abc", "expected an integer, got 'abc'"),
        (positive_int, "1.5", "expected an integer, got '1.5'"),
        (positive_int, "", "expected an integer, got ''"),
        (seed_int, "-1", "must be >= 0, got -1"),
        (seed_int, "1e3", "expected an integer, got '1e3'"),
        (n_control_int, "0", "must be positive, got 0"),
        (n_control_int, str(MAX_N_CONTROL + 1), f"must be at most {MAX_N_CONTROL}, got 1001"),
        (n_control_int, "many", "expected an integer, got 'many'"),
    ],
)
def test_bad_values_are_refused_with_one_line(parse, text, message):
    with pytest.raises(argparse.ArgumentTypeError) as info:
        parse(text)
    assert str(info.value) == message


def test_argparse_exits_2_naming_the_flag(capsys):
    parser = argparse.ArgumentParser(prog="uav-spline")
    parser.add_argument("--seed", type=seed_int, default=0)
    parser.add_argument("--n-control", type=n_control_int, default=14)
    parser.add_argument("--seeds", type=positive_int, default=1)
    args = parser.parse_args(["--seed", "5", "--n-control", "20", "--seeds", "3"])
    assert (args.seed, args.n_control, args.seeds) == (5, 20, 3)
    for argv, message in [
        (["--seed=-1"], "argument --seed: must be >= 0, got -1"),
        (["--n-control", "5000"], f"argument --n-control: must be at most {MAX_N_CONTROL}"),
        (["--seeds", "two"], "argument --seeds: expected an integer, got 'two'"),
    ]:
        with pytest.raises(SystemExit) as info:
            parser.parse_args(argv)
        assert info.value.code == 2
        assert message in capsys.readouterr().err
