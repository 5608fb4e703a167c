"""Fingerprints that tell whether two trees of this project train and evaluate alike (docs/reproducibility.md).

Run against any tree, the current one or an old commit unpacked with ``git archive COMMIT | tar -x -C TREE``:

    PYTHONPATH=TREE python docs/reproducibility/fingerprint.py train --arm unshielded --timesteps 1000000 --out DIR
    PYTHONPATH=TREE python docs/reproducibility/fingerprint.py deploy --model RUN/model.zip

``train`` trains one ``ca-compare`` arm's seed-0 training exactly as ``ca-compare`` does (its ``training_args``) and
prints the sha256 of the policy's parameters; ``deploy`` rolls one saved policy out under the robust law on the
first two evaluation sets of ``ca-compare`` (3 episodes each, 200 steps) and prints the sha256 of the metrics.
Both use only names that ca-compare has had since 2026-12-13, so that old trees run them unchanged.
"""

import argparse
import hashlib
import io
import json
import sys
import zipfile
from pathlib import Path


def policy_digest(model: Path) -> str:
    """sha256 (16 hex digits) of an SB3 model's policy parameters, in key order."""
    import torch

    with zipfile.ZipFile(model) as archive:
        state = torch.load(io.BytesIO(archive.read("policy.pth")), map_location="cpu")
    digest = hashlib.sha256()
    for key in sorted(state):
        digest.update(key.encode())
        digest.update(state[key].numpy().tobytes())
    return digest.hexdigest()[:16]


def train_fingerprint(arm: str, timesteps: int, out: Path) -> str:
    """Train ``arm``'s seed-0 training into ``out`` as ca-compare does; the digest of its policy."""
    import train.compare as compare
    from train.train import train

    condition = next(c for c in compare.CONDITIONS if c.name == arm)
    args = compare.training_args(condition, 0, timesteps, out)
    train(args)
    return policy_digest(Path(args.run_dir) / "model.zip")


def deploy_fingerprint(model: Path) -> str:
    """The saved policy under the robust law on ca-compare's first two evaluation sets: sha256 of the metrics."""
    import torch

    import train.compare as compare
    from agents import SB3Policy
    from train.rollout import rollout

    torch.set_num_threads(1)
    policy, metrics = SB3Policy(str(model)), {}
    for k, eval_set in enumerate(compare.EVAL_SETS[:2]):
        for arguments in ((4, None, {}), (4, None), (4,)):  # EvalSet.config's signature has grown since
            try:
                config = eval_set.config(*arguments)
                break
            except TypeError:
                continue
        seeds = [compare.EVAL_SEED_BASE + 100 * k + e for e in range(3)]
        result = rollout(config.replace(max_steps=200), policy, seeds, law="robust").metrics
        metrics[eval_set.name] = {name: result[name] for name in ("goals_reached", "violations_per_1000_agent_steps",
                                                                  "mean_correction", "intervention_rate",
                                                                  "min_separation")}
    return hashlib.sha256(json.dumps(metrics, sort_keys=True).encode()).hexdigest()[:12]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="what", required=True)
    trained = sub.add_parser("train", help="train one arm's seed-0 training; print its policy digest")
    trained.add_argument("--arm", default="unshielded", help="a ca-compare arm of the default five")
    trained.add_argument("--timesteps", type=int, default=1_000_000, help="agent-steps")
    trained.add_argument("--out", type=Path, required=True, help="results folder (runs/ is created in it)")
    deployed = sub.add_parser("deploy", help="roll a saved policy out under robust; print the metrics digest")
    deployed.add_argument("--model", type=Path, required=True, help="an SB3 model.zip")
    args = parser.parse_args(argv)
    if args.what == "train":
        print(train_fingerprint(args.arm, args.timesteps, args.out))
    else:
        if not args.model.is_file():
            parser.error(f"argument --model: no file at {args.model}")
        print(deploy_fingerprint(args.model))
    return 0


if __name__ == "__main__":
    sys.exit(main())
