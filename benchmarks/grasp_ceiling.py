"""How often any grasp of the chooser's kind holds: the success no grasp policy can pass on an
evaluation's seeded episodes.

    $ .venv/bin/python benchmarks/grasp_ceiling.py --objects oofval --split test --episodes 400 \
          ev-a:heuristic ev-a:model ev-a:random ev-b:model --tries 100 --until 1000 --csv ceiling.csv

Each argument RUN:POLICY names a policy of an `evaluate-in-sim --out RUN` folder; all must hold
the evaluation's episodes (--objects, --split, --seed, --episodes as it ran; checked on the
object each episode drew). An episode any of them won is graspable. On every episode the
first of them lost, the scene is set up again from the episode's seed (the same object and
pose every policy met) and random grasps are run one after another, each a uniformly drawn
point of the silhouette and one of the 18 angles (what the model chooser scores), with the
evaluation's long schedule: ``--tries`` of them, then more while none has held, up to
``--until``.

Prints the first policy's success, the share of episodes some listed policy won, and the
ceiling (the share of episodes in which some grasp held, a listed policy's or a try's), each
with its Wilson interval and its 95% interval over objects; then, over the searched episodes,
the share of random grasps that held (how rare a grasp that holds is where the first policy's
failed) and the objects on which none did. A ceiling found this way is a lower bound: a grasp
rarer than one in ``--until`` can be missed.

With ``--repeat N`` the first policy's own grasp of each searched episode (its point and angle
as the evaluation wrote them) is run again on the same scene: once as it was, which must give
the evaluation's outcome, and N times with its point moved ``--jitter`` m (default 0.5 mm, a
quarter of a patch pixel) in a seeded random direction. The share of moved repeats that held
says whether an episode's outcome is the scene's (repeats agree with it) or the grasp's luck
(they split), which no reading of the image can foresee.
"""

from __future__ import annotations

import argparse
import collections
import csv
import sys

import numpy as np

SEARCH_SALT = 7919  # the tries draw from their own stream, apart from every policy's
REPEAT_SALT = 7927  # and the repeats' directions from theirs

_WORKER: dict = {}


def _prepare(objects: str | None, split: str, seed: int, tries: int, until: int, models: tuple = ()) -> None:
    from pushgrasp.assets.index import load_objects
    from pushgrasp.evaluate.rollouts import EvalEpisodes
    from pushgrasp.learn.policy import grasp_model

    _WORKER["eps"] = EvalEpisodes(load_objects(objects).split(split), seed, "grasp")
    _WORKER["tries"], _WORKER["until"] = tries, until
    _WORKER["models"] = [grasp_model(checkpoint=m, threads=1) for m in models]


def _model_rows(scores: list[list[float]], held: list[bool]) -> dict:
    """Per model, over an episode's first ``tries`` grasps: the AUC of its logits for held
    against not (None unless both happened), and whether its best-scored grasp held."""
    from pushgrasp.learn.train import roc_auc

    out = {}
    y = np.array(held, dtype=bool)
    for k, logits in enumerate(np.array(scores).T if scores else []):
        out[f"auc_m{k}"] = roc_auc(logits, y) if 0 < y.sum() < len(y) else None
        out[f"best_held_m{k}"] = int(y[int(np.argmax(logits))])
    return out


def _search(i: int) -> dict:
    """Random grasps on episode i's scene: ``tries`` of them, then more while none has held,
    up to ``until``. Its row: how many ran, how many held, the first that held."""
    from pushgrasp.episodes.policies import make
    from pushgrasp.episodes.scene import Discard, observe
    from pushgrasp.episodes.tasks import execute_grasp

    eps, policy = _WORKER["eps"], make("grasp", "random")
    rng = np.random.default_rng([eps.seed_of(i), SEARCH_SALT])
    row = {"episode": i, "object_id": None, "tries": 0, "held": 0, "held_in_tries": 0, "first_held": None}
    reasons, scores, outcomes = collections.Counter(), [], []
    while row["tries"] < _WORKER["until"] and not (row["held"] and row["tries"] >= _WORKER["tries"]):
        cell, scene = eps.get(i)
        row["object_id"] = cell.obj.object_id
        try:
            obs = observe(cell, scene)
        except Discard as err:  # the evaluation discarded it too: no policy met it
            return row | {"reasons": f"scene: {err}"}
        row["tries"] += 1
        action = None
        try:
            action = policy(obs, rng)
            outcome = execute_grasp(cell, action)
            held, reason = outcome.success, outcome.reason
        except Discard as err:
            held, reason = False, str(err)
        reasons[reason] += 1
        if _WORKER["models"] and action is not None and row["tries"] <= _WORKER["tries"]:
            scores.append([float(m.scores(obs, action.xy[None])[0, action.angle_index]) for m in _WORKER["models"]])
            outcomes.append(bool(held))
        if held and not row["held"]:
            row |= {"first_held": row["tries"], "x": float(action.xy[0]), "y": float(action.xy[1]),
                    "angle_index": action.angle_index}
        row["held"] += int(held)
        row["held_in_tries"] += int(held and row["tries"] <= _WORKER["tries"])
    return row | _model_rows(scores, outcomes) | {"reasons": "; ".join(f"{k} {v}" for k, v in reasons.most_common())}


def _repeat(job: tuple) -> dict:
    """The first policy's grasp (point, angle) of episode i run again on its scene: unmoved,
    then ``repeats`` times moved ``jitter`` m in seeded directions."""
    from pushgrasp.episodes.policies import GraspAction
    from pushgrasp.episodes.scene import Discard, observe
    from pushgrasp.episodes.tasks import execute_grasp

    i, xy, angle, repeats, jitter = job
    eps = _WORKER["eps"]
    rng = np.random.default_rng([eps.seed_of(i), REPEAT_SALT])
    turns = rng.uniform(0, 2 * np.pi, repeats)
    offsets = [np.zeros(2), *(jitter * np.array([np.cos(t), np.sin(t)]) for t in turns)]  # unmoved first
    held = []
    for offset in offsets:
        cell, scene = eps.get(i)
        observe(cell, scene)  # the scene as the policy met it, the frame drawn as in the evaluation
        try:
            held.append(bool(execute_grasp(cell, GraspAction(xy + offset, angle)).success))
        except Discard:
            held.append(False)
    return {"episode": i, "unmoved": int(held[0]), "moved_held": int(sum(held[1:]))}


def _first_grasps(spec: str) -> dict[int, tuple[np.ndarray, int]]:
    """Episode -> (point, angle index) of RUN:POLICY's grasps, as its evaluation wrote them."""
    from pushgrasp.evaluate.cli import grasp_rows

    folder, _, policy = spec.rpartition(":")
    return {i: (np.array([float(r["x"]), float(r["y"])]), int(r["angle_index"]))
            for i, r in grasp_rows(folder, policy).items()}


def _rate(name: str, wins: list[int], objects: list[str]) -> str:
    from pushgrasp.evaluate.stats import difference_by_object, wilson

    lo, hi = wilson(sum(wins), len(wins))
    by_object = difference_by_object(wins, [0] * len(wins), objects)["ci95_by_object"]
    return (f"{name:<34} {sum(wins):>4} / {len(wins)}  {100 * np.mean(wins):5.1f}%  Wilson [{100 * lo:.1f}, "
            f"{100 * hi:.1f}]  over objects [{100 * by_object[0]:.1f}, {100 * by_object[1]:.1f}]")


def main() -> None:
    from pushgrasp import headless

    headless()
    from tqdm import tqdm

    from pushgrasp.backends import run_jobs
    from pushgrasp.evaluate.cli import policy_outcomes

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("runs", nargs="+", metavar="RUN:POLICY", help="the first one's lost episodes are searched")
    p.add_argument("--objects", default=None, help="the evaluation's object set (default: the shipped one)")
    p.add_argument("--split", default="test")
    p.add_argument("--seed", type=int, default=0, help="the evaluation's --seed")
    p.add_argument("--episodes", type=int, required=True, help="the evaluation's --episodes")
    p.add_argument("--tries", type=int, default=100, help="random grasps tried on each searched episode")
    p.add_argument("--until", type=int, default=None,
                   help="go on past --tries while none has held, up to this many (default: --tries)")
    p.add_argument("--score", action="append", default=[], metavar="CHECKPOINT",
                   help="a grasp model that scores every try (of the first --tries); repeat for more")
    p.add_argument("--also-won", type=int, default=0, metavar="N",
                   help="also try the first N episodes the first policy won, to compare the models' scores there")
    p.add_argument("--repeat", type=int, default=0, metavar="N",
                   help="also run the first policy's own grasp again on each searched episode, unmoved and N times moved")
    p.add_argument("--jitter", type=float, default=0.0005, help="m each of --repeat's runs moves the grasp point")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--csv", default=None, help="write one row per searched episode here")
    a = p.parse_args()
    a.until = a.tries if a.until is None else a.until
    if a.tries < 1 or a.episodes < 1 or a.until < a.tries or a.also_won < 0 or a.repeat < 0 or a.jitter < 0:
        p.error("--tries and --episodes must be at least 1, --until at least --tries, --also-won, --repeat "
                "and --jitter at least 0")

    won, objects = {}, {}
    for spec in a.runs:
        try:
            rows = policy_outcomes(spec)
        except ValueError as err:
            sys.exit(str(err))
        if sorted(rows) != list(range(a.episodes)):
            sys.exit(f"{spec} holds {len(rows)} grasp episodes, not episodes 0..{a.episodes - 1}")
        for i, (_, obj) in rows.items():
            if objects.setdefault(i, obj) != obj:
                sys.exit(f"episode {i} drew {objects[i]} in one run and {obj} in {spec}: not the same episodes")
        won[spec] = rows
    episodes = list(range(a.episodes))
    first = won[a.runs[0]]
    lost = [i for i in episodes if not first[i][0]]
    contrast = [i for i in episodes if first[i][0]][:a.also_won]

    found = {}
    jobs = lost + contrast
    with tqdm(total=len(jobs), desc="search", unit="ep", mininterval=30 if not sys.stderr.isatty() else 0.1) as bar:
        for row in run_jobs(_search, jobs, min(a.workers, max(1, len(jobs))), init=_prepare,
                            initargs=(a.objects, a.split, a.seed, a.tries, a.until, tuple(a.score))):
            if row["object_id"] != objects[row["episode"]]:
                sys.exit(f"episode {row['episode']} drew {row['object_id']} here and {objects[row['episode']]} "
                         "in the evaluation: give the evaluation's --objects, --split and --seed")
            found[row["episode"]] = row
            bar.update(1)

    names = [objects[i] for i in episodes]
    any_listed = [int(any(won[s][i][0] for s in a.runs)) for i in episodes]
    ceiling = [int(any_listed[i] or (i in found and found[i]["held"] > 0)) for i in episodes]
    print(f"{a.episodes} episodes on {len(set(names))} objects; {len(lost)} lost by {a.runs[0]}, on each "
          f"{a.tries} random grasps, then up to {a.until} while none held")
    print(_rate(a.runs[0], [first[i][0] for i in episodes], names))
    print(_rate("any listed policy", any_listed, names))
    print(_rate("ceiling (some grasp held)", ceiling, names))
    for label, group in ((f"lost by {a.runs[0]}", lost), (f"won by {a.runs[0]}", contrast)):
        full = [found[i] for i in group if found[i]["tries"] >= a.tries]
        if not full:
            continue
        share = np.array([r["held_in_tries"] / a.tries for r in full])
        print(f"{len(full)} episodes {label}: share of the {a.tries} random grasps that held, mean {share.mean():.3f}, "
              f"median {np.median(share):.3f}, quartiles {np.percentile(share, 25):.3f} / "
              f"{np.percentile(share, 75):.3f}; none held in {int((share == 0).sum())}")
        for k, model in enumerate(a.score):
            aucs = [r[f"auc_m{k}"] for r in full if r.get(f"auc_m{k}") is not None]
            best = [r[f"best_held_m{k}"] for r in full]
            ranking = (f"mean {np.mean(aucs):.3f} over the {len(aucs)} episodes with both" if aucs
                       else "none: no episode had tries that held and tries that did not")
            print(f"  {model}: its best-scored try held in {sum(best)} of {len(best)} "
                  f"({100 * np.mean(best):.1f}%; a random one of the tries, {100 * share.mean():.1f}%); "
                  f"within an episode, AUC of its score for held against not, {ranking}")
    if a.repeat:
        grasps = _first_grasps(a.runs[0])
        again = {r["episode"]: r for r in run_jobs(
            _repeat, [(i, *grasps[i], a.repeat, a.jitter) for i in jobs], min(a.workers, max(1, len(jobs))),
            init=_prepare, initargs=(a.objects, a.split, a.seed, a.tries, a.until))}
        same = sum(again[i]["unmoved"] == first[i][0] for i in jobs)
        print(f"{a.runs[0]}'s own grasp run again: unmoved, the evaluation's outcome in {same} of {len(jobs)}")
        for label, group in ((f"lost by {a.runs[0]}", lost), (f"won by {a.runs[0]}", contrast)):
            if group:
                share = np.array([again[i]["moved_held"] / a.repeat for i in group])
                print(f"  {len(group)} episodes {label}: share of {a.repeat} runs moved {1000 * a.jitter:g} mm that held, "
                      f"mean {share.mean():.3f}, median {np.median(share):.3f}, quartiles "
                      f"{np.percentile(share, 25):.3f} / {np.percentile(share, 75):.3f}; none held in "
                      f"{int((share == 0).sum())}, all in {int((share == 1).sum())}, at least half in "
                      f"{int((share >= 0.5).sum())}")
        for i in found:
            found[i] |= {"unmoved": again[i]["unmoved"], "moved_held": again[i]["moved_held"]}
    late = sorted(r["first_held"] for r in found.values() if r["first_held"] and r["first_held"] > a.tries)
    if late:
        print(f"held only past {a.tries} tries: {len(late)} episodes, first at {', '.join(map(str, late))}")
    never = collections.Counter(found[i]["object_id"] for i in lost if found[i]["held"] == 0)
    for obj, n in sorted(never.items()):
        print(f"  no grasp held in {n} of the {names.count(obj)} episodes of {obj}")
    if a.csv:
        keys = ["episode", "object_id", "tries", "held", "held_in_tries", "first_held", "x", "y", "angle_index",
                *[f"{m}_m{k}" for k in range(len(a.score)) for m in ("auc", "best_held")],
                *(["unmoved", "moved_held"] if a.repeat else []), "reasons"]
        with open(a.csv, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=keys)
            w.writeheader()
            w.writerows(found[i] for i in sorted(found))


if __name__ == "__main__":
    main()
