import re

from tests.helpers import benchmark_script


def test_settled_frames_counts_add_up(capsys):
    benchmark_script("settled_frames").main(["--split", "test", "--drops", "2"])
    out = capsys.readouterr().out
    assert "20 objects" in out and "40 in all" in out, out
    moving = int(re.search(r"when the frame is drawn: (\d+)", out).group(1))
    moved, objects = (int(x) for x in re.search(r"in the 0.4 s after: (\d+) .*on (\d+) objects", out).groups())
    named = [int(n) for n in re.findall(r"\((\d+)\)", out.split("objects")[-1])]
    assert 0 <= moving <= 40 and moved == sum(named) and objects == len(named), out
