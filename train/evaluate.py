"""``ca-eval``: evaluate a policy, with or without a shield, and report safety metrics.

In the style of cleanrl, the :class:`EvalArgs` dataclass *is* the command line (through
:mod:`train.cli`, shared by every command): every field becomes a flag, and so does every
field of :class:`ca_env.EnvConfig` (generated from ``dataclasses.fields``, so a new config
field appears here automatically, with the help text of its ``metadata``). The script
reads top to bottom:

1. :func:`parse_args` turns ``argv`` into an :class:`EvalArgs` and checks everything it
   can before any long work starts (argparse errors exit with code 2);
2. :func:`evaluate` runs every episode in one batch through :func:`train.rollout.rollout`,
   writes the JSON summary, then the separation plot and the GIF of the first episode;
3. :func:`main` is the console script: it prints a short table and maps errors and
   Ctrl-C to exit codes (2: bad arguments, 130: interrupted).

Examples::

    ca-eval --scenario antipodal --n-agents 8 --policy goal --episodes 3 --json out.json
    ca-eval --scenario random --n-agents 16 --shield many-vehicle --gif first.gif
    ca-eval --scenario-file my_start.json --policy runs/ppo/model.zip --plot sep.png
    ca-eval --scenario random --n-agents 100000 --shield robust --episodes 1 --max-steps 200 --image swarm.png
    ca-eval --policy runs/rllib_run     # a ca-train --backend rllib run (the [ray] extra)
    ca-eval --policy runs/mappo/model.pt --scenario random --n-agents 8   # a ca-train --backend torchrl run
    ca-eval --policy runs/ppo/model.zip --shield none --conditions '{}'   # not under its training's shield and link

A trained model (``--policy RUN/model.zip``, ``RUN/model.pt`` or an RLlib run folder) is evaluated under the shield,
its options and the link (``--conditions``) its run folder's ``config.json`` records, unless
``--shield``, ``--shield-option`` or ``--conditions`` is given; one line on stdout says so.

Episode ``k`` uses reset seed ``seed + k``; the ``random`` policy of episode ``k`` draws
from its own generator seeded with the same number, so every episode, the GIF's
included, can be reproduced on its own.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from agents import SCRIPTED, ArrayPolicy, make_policy
from ca_env.config import DIMS, START_CHECKS, TASKS, EnvConfig
from ca_env.core import RESET_OPTION_KEYS, SwarmCore, check_link_memory
from ca_env.neighbors import DENSE_LIMIT
from ca_env.scenarios import SCENARIOS
from shield.filter import Shield, filter_accelerations
from train import cli
from train.provenance import provenance as made_by

#: Steps per episode, or agent-steps in all (a swarm of 100,000 flies 2 M in 20 steps), above which a
#: progress bar is shown (unless ``--no-progress``).
PROGRESS_MIN_STEPS = 300
PROGRESS_MIN_AGENT_STEPS = 2_000_000
#: The GIF keeps at most this many frames; a longer episode is subsampled.
GIF_MAX_FRAMES = 400
#: Most vehicles for ``--gif``: at 1,000 a frame is already a mesh of goal lines and markers (and a
#: frame of 100,000 would take seconds); ``--image`` draws a still that stays readable at any N.
GIF_MAX_AGENTS = 1000
#: EnvConfig fields that are not flags of ``ca-eval``.
SKIPPED_CONFIG_FIELDS = ("render_mode",)
#: Keys of a ``--scenario-file``; ``velocities`` may be left out (vehicles start at rest).
SCENARIO_FILE_REQUIRED = ("positions", "goals")


_key_value = cli.key_value  # KEY=VALUE of --shield-option


@dataclass
class EvalArgs:
    """Arguments of ``ca-eval``; each field is a flag, ``config`` expands to one flag per EnvConfig field."""

    policy: str = cli.arg("goal", metavar="goal|random|zero|pursuer|PATH.zip|PATH.pt|RUN",
                          help="scripted policy name, a stable-baselines3 model saved by ca-train (model.zip), a MAPPO "
                               "model of ca-train --backend torchrl (model.pt), or the run folder of ca-train "
                               "--backend rllib (its RLlib checkpoint; needs the [ray] extra)")
    episodes: int = cli.episodes_arg(5, help="number of episodes, run side by side in one batch (episode k has reset "
                                             "seed S + k, S from --seed)")
    seed: int = cli.seed_arg(0, help="episode k uses reset seed S + k (and policy seed S + k for 'random')")
    shield: str = cli.shield_arg("none", help="shield law between the policy and the vehicles (a trained model: the "
                                             "law of its training when not given)")
    shield_options: dict[str, Any] = cli.arg(factory=dict, flag="--shield-option", action="append", type=cli.key_value,
                                             metavar="KEY=VALUE",
                                             help="option of the shield law (repeatable); VALUE is parsed as JSON when "
                                                  "possible (a trained model: its training's options when neither "
                                                  "--shield nor --shield-option is given)")
    conditions: str | None = cli.conditions_arg(help="the communication and sensing link (a trained model: the link "
                                                     "of its training when not given); the EnvConfig flags below "
                                                     "(--latency, ...) override single fields")
    scenario_file: str | None = cli.arg(None, metavar="PATH",
                                        help='JSON starting state {"positions": [[x, y], ...], "goals": [...], '
                                             '"velocities": [...] (optional, default at rest)}; N is inferred')
    json: str | None = cli.arg(None, metavar="PATH", help="write the JSON summary here")
    gif: str | None = cli.arg(None, metavar="PATH", help="record the first episode as a GIF")
    plot: str | None = cli.arg(None, metavar="PATH", help="plot the first episode's pair separations against time (PNG)")
    image: str | None = cli.arg(None, metavar="PATH",
                                help="a still of the first episode's last step (PNG): vehicle density over the field and "
                                     "an inset of d_min disks, overridden vehicles in red; readable at any N, where a "
                                     "GIF of 100,000 vehicles is not")
    progress: bool = cli.progress_arg(help="progress bar")
    config: EnvConfig = field(default_factory=EnvConfig)
    #: What was taken from a trained model's run folder (one line for stdout), or None: not a flag.
    setup_note: str | None = field(default=None, repr=False)

    @property
    def seeds(self) -> list[int]:
        """Reset seeds of the episodes: ``seed, seed + 1, ...`` (``--seed S --episodes COUNT``)."""
        return cli.seed_list(self.seed, self.episodes)


# --- the command line, generated from the dataclasses -------------------------------------------

def _flag(name: str) -> str:
    return cli.flag_name(name)


def build_parser() -> argparse.ArgumentParser:
    """The argparse parser of ``ca-eval``: EvalArgs' fields, then one flag per EnvConfig field."""
    parser = cli.build_parser(
        EvalArgs, prog="ca-eval",
        description="Evaluate a policy on the quadrotor-swarm env, optionally shielded, and report "
        "separation violations, goals reached and shield activity.",
    )
    group = parser.add_argument_group(
        "environment (EnvConfig fields; unset flags keep the EnvConfig default)",
    )
    # Unset flags are absent from the namespace, so EnvConfig applies its own default.
    cli.add_fields(group, EnvConfig, prefix="config.", skip=SKIPPED_CONFIG_FIELDS, suppress_defaults=True,
                   default_label="EnvConfig default", overrides={
                       "scenario": {"argparse": {"choices": sorted(SCENARIOS)}},
                       "start_check": {"argparse": {"choices": list(START_CHECKS)}},
                       "task": {"argparse": {"choices": list(TASKS)}},
                       "n_agents": cli.n_agents_arg(None, many=False),  # the shared --n-agents, one value here
                   })
    return parser


# --- the scenario file ----------------------------------------------------------------------------

def load_scenario_file(path: str | Path) -> dict[str, np.ndarray]:
    """Read a starting state: ``positions`` and ``goals`` (and optional ``velocities``), each N x 2.

    Returns:
        ``{"positions", "velocities", "goals"}`` as ``(N, 2)`` float arrays, to pass as
        reset options; missing velocities are zeros.

    Raises:
        FileNotFoundError: no such file.
        ValueError: not JSON, not an object, missing or unknown keys, a value that is not
            an N x 2 list of finite numbers, or arrays of different N. The message names
            the file and the problem.
    """
    path = Path(path)
    where = f"scenario file {str(path)!r}"
    if not path.is_file():
        raise FileNotFoundError(f"{where}: no such file")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as error:
        raise ValueError(f"{where}: invalid JSON: {error}") from None
    if not isinstance(data, dict):
        raise ValueError(f"{where}: expected a JSON object with keys {list(RESET_OPTION_KEYS)}, got a {type(data).__name__}")
    missing = [key for key in SCENARIO_FILE_REQUIRED if key not in data]
    extra = sorted(set(data) - set(RESET_OPTION_KEYS))
    if missing or extra:
        problems = ([f"missing key(s) {missing}"] if missing else []) + ([f"unknown key(s) {extra}"] if extra else [])
        raise ValueError(f"{where}: {' and '.join(problems)}; expected {list(SCENARIO_FILE_REQUIRED)} and optionally 'velocities'")
    arrays: dict[str, np.ndarray] = {}
    for key in RESET_OPTION_KEYS:
        if key not in data:
            continue
        try:
            array = np.asarray(data[key], dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"{where}: {key!r} must be an N x 2 list of numbers") from None
        if array.ndim != 2 or array.shape[1] != 2 or array.shape[0] < 1:
            raise ValueError(f"{where}: {key!r} must be an N x 2 list of numbers, got shape {array.shape}")
        if not np.all(np.isfinite(array)):
            raise ValueError(f"{where}: {key!r} contains NaN, infinite or null values")
        arrays[key] = array
    n = arrays["positions"].shape[0]
    arrays.setdefault("velocities", np.zeros((n, 2)))
    for key, array in arrays.items():
        if array.shape[0] != n:
            raise ValueError(f"{where}: {key!r} has {array.shape[0]} rows but 'positions' has {n}")
    return {key: arrays[key] for key in RESET_OPTION_KEYS}


# --- a trained model's own setup ---------------------------------------------------------------------

def training_setup(policy: str) -> dict[str, Any] | None:
    """The shield and link a trained model was trained with, from its run folder's ``config.json``.

    Args:
        policy: ``--policy``: a scripted name (None), an SB3 ``model.zip`` (its folder's config.json) or an
            RLlib run folder.

    Returns:
        ``{"path", "shield", "shield_options", "conditions", "dim"}`` (``conditions`` the ``--conditions`` text of
        the training, or None for the ideal link; ``dim`` its ``--dim``, 2 for a run made before the flag), or None
        where no ca-train ``config.json`` lies beside the model (a model from elsewhere).

    Raises:
        ValueError: naming ``--policy``, a ``config.json`` that cannot be read as ca-train's.
    """
    if policy in SCRIPTED:
        return None
    where = Path(policy)
    path = (where if where.is_dir() else where.parent) / "config.json"
    if not path.is_file():
        return None
    try:
        saved = json.loads(path.read_text(encoding="utf-8"))["args"]
        law = saved.get("shield", "none")
        options = dict(saved.get("shield_options") or {})
        conditions = saved.get("env_conditions")
        dim = saved.get("dim", 2)
        if not isinstance(law, str) or not (conditions is None or isinstance(conditions, str)):
            raise TypeError("shield or env_conditions of the wrong type")
        if not (isinstance(dim, int) and not isinstance(dim, bool) and dim in DIMS):
            raise TypeError(f"dim must be one of {list(DIMS)}, got {dim!r}")
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as error:
        raise ValueError(f"argument --policy: {str(path)!r} is not a ca-train config.json ({error})") from None
    return {"path": str(path), "shield": law, "shield_options": options, "conditions": conditions, "dim": dim}


def apply_training_setup(namespace: dict[str, Any], given: set[str],
                         overrides: dict[str, Any] | None = None) -> str | None:
    """Evaluate a trained model under its training's shield, link and dimension where the command line does not say.

    ``namespace`` (parsed flags) is changed in place: ``shield`` unless ``--shield`` was given, its
    ``shield_options`` unless ``--shield`` or ``--shield-option`` was, ``conditions`` unless ``--conditions``
    was; ``overrides`` (the EnvConfig flags given) gets the training's ``dim`` unless ``--dim`` was. Returns the
    line that says what was taken, or None (a scripted policy, or nothing taken).
    """
    setup = training_setup(namespace["policy"])
    if setup is None:
        return None
    taken = []
    if "shield" not in given:
        namespace["shield"] = setup["shield"]
        if "shield_options" not in given:
            namespace["shield_options"] = dict(setup["shield_options"])
        options = namespace["shield_options"]
        taken.append(f"shield {setup['shield']}" + (f" {json.dumps(options)}" if options else ""))
    if "conditions" not in given:
        namespace["conditions"] = setup["conditions"]
        taken.append(f"link {setup['conditions'] or 'ideal'}")
    if overrides is not None and "dim" not in overrides:
        overrides["dim"] = setup["dim"]
        if setup["dim"] != 2:  # a planar run's line stays as it was
            taken.append(f"dim {setup['dim']}")
    if not taken:
        return None
    return (f"evaluating under the {' and '.join(taken)} of its training ({setup['path']}); "
            "--shield and --conditions choose others")


# --- parsing and checking -----------------------------------------------------------------------

def _config_error_flag(message: str) -> str:
    """The flag a config error message is about (messages name ``EnvConfig.<field>``)."""
    match = re.search(r"EnvConfig\.(\w+)", message) or re.search(r"^(scenario_params)", message)
    return f"argument {_flag(match.group(1))}: " if match else ""


def check_setup(args: EvalArgs, reset_options: dict[str, np.ndarray] | None = None) -> None:
    """Fail fast, before any long work: the first episode's reset, the policy and the shield law.

    Raises:
        ValueError: with a message that says which argument is wrong.
        FileNotFoundError: a model path that does not exist.
    """
    config = args.config
    for flag, path, suffix in (("--json", args.json, None), ("--gif", args.gif, ".gif"), ("--plot", args.plot, ".png"),
                               ("--image", args.image, ".png")):
        if path is not None and suffix is not None and Path(path).suffix.lower() != suffix:
            raise ValueError(f"argument {flag}: the path must end in {suffix}, got {str(path)!r}")
        cli.check_output_file(path, flag)
    if args.gif is not None and config.n_agents > GIF_MAX_AGENTS:
        raise ValueError(f"argument --gif: a GIF of {config.n_agents} vehicles is not readable (at most "
                         f"{GIF_MAX_AGENTS}); use --image PATH.png, a still of the density and an inset")
    if reset_options is not None and reset_options["positions"].shape[0] != config.n_agents:
        raise ValueError(f"argument --n-agents: {config.n_agents} does not match the "
                         f"{reset_options['positions'].shape[0]} vehicles of scenario file {args.scenario_file!r}")
    from_file = reset_options is not None
    where = f"scenario {config.scenario!r} with scenario_params {config.scenario_params}"
    start_flag = "--scenario-params" if config.scenario_params else "--scenario"
    # Every episode runs side by side in one batch: N x N tables (communication conditions, the robust law's
    # received views) must fit for all of them, checked before any is allocated.
    view_check = None
    if config.has_conditions:  # the law's memory bound on its received views (robust's), if it has one
        from shield.registry import law_spec

        try:
            view_check = law_spec(args.shield).resolved("view_check")
        except ValueError as error:
            raise ValueError(f"argument --shield: {error}") from None
    try:
        check_link_memory(config, args.episodes)
        if view_check is not None:
            view_check(args.episodes, config.n_agents)
    except ValueError as error:
        raise ValueError(f"argument --n-agents: {error} (ca-eval runs its {args.episodes} episodes, --episodes, side "
                         "by side as copies)") from None
    core = SwarmCore(config, batch_size=1)
    try:
        core.reset(seeds=[args.seed], options=reset_options)
    except ValueError as error:
        if from_file and "reset options" in str(error):
            raise ValueError(f"argument --scenario-file: scenario file {args.scenario_file!r}: {error}") from None
        raise ValueError(f"argument {start_flag}: {where}: {error}") from None
    except (ArithmeticError, TypeError) as error:  # a parameter the scenario's arithmetic cannot use
        raise ValueError(f"argument {start_flag}: {where}: {type(error).__name__}: {error}") from None
    for name in ("positions", "velocities", "goals"):
        if not np.all(np.isfinite(getattr(core, name))):
            source = f"argument --scenario-file: scenario file {args.scenario_file!r}" if from_file \
                else f"argument {start_flag}: {where}"
            raise ValueError(f"{source}: the start has NaN or infinite {name}")
    if args.policy not in SCRIPTED and Path(args.policy).is_dir():
        from train import rllib

        if rllib.module_path(args.policy) is None:
            raise FileNotFoundError(f"argument --policy: {args.policy!r} is a folder without an RLlib checkpoint "
                                    f"({rllib.CHECKPOINT_DIR}/ of a ca-train --backend rllib run)")
        try:
            rllib.require_ray("ca-eval of an RLlib run")
        except ModuleNotFoundError as error:
            raise ValueError(f"argument --policy: {error}") from None
    elif args.policy not in SCRIPTED:
        path = Path(args.policy)
        if not args.policy.endswith((".zip", ".pt")) and not path.exists():
            raise ValueError(f"argument --policy: unknown policy {args.policy!r}; use one of {list(SCRIPTED)} "
                             "or a path to a saved model (SB3 .zip, MAPPO .pt)")
        if not path.is_file():
            raise FileNotFoundError(f"argument --policy: no model file at {args.policy!r}")
        if args.policy.endswith(".pt"):  # a MAPPO model: readable, and made for this observation
            try:
                make_policy(args.policy, config)
            except ValueError as error:
                raise ValueError(f"argument --policy: {error}") from None
    # The law alone first (blamed on --shield), then with its options (blamed on --shield-option):
    # the shield object every step uses, and one call on the real start.
    for flag, options in (("--shield", {}), ("--shield-option", args.shield_options)):
        if flag == "--shield-option" and not options:
            break
        try:
            Shield.for_config(args.shield, config, **options)
            filter_accelerations(
                core.positions[0], core.velocities[0], np.zeros_like(core.positions[0]),
                d_min=config.d_min, a_max=core.a_max[0], dt=config.dt, law=args.shield, **options,
            )
        except ImportError as error:
            raise ValueError(f"argument --shield: law {args.shield!r} is not available ({error})") from None
        except (ValueError, TypeError) as error:
            raise ValueError(f"argument {flag}: {error}") from None


def parse_args(argv: Sequence[str] | None = None) -> EvalArgs:
    """Parse and check the command line; any problem exits through ``parser.error`` (code 2)."""
    parser = build_parser()
    namespace = vars(parser.parse_args(argv))
    overrides = {key.split(".", 1)[1]: namespace.pop(key) for key in list(namespace) if key.startswith("config.")}
    namespace["shield_options"] = dict(namespace["shield_options"] or [])
    try:
        namespace["setup_note"] = apply_training_setup(namespace, cli.given_dests(parser, argv), overrides)
        link = cli.env_conditions(namespace["conditions"], "--conditions")
        cli.check_conditions(link, "--conditions")
    except ValueError as error:
        parser.error(str(error))
    overrides = {**link, **overrides}  # a single field's flag (--latency, ...) wins over --conditions
    reset_options = None
    if namespace["scenario_file"] is not None:
        try:
            reset_options = load_scenario_file(namespace["scenario_file"])
        except (FileNotFoundError, ValueError) as error:
            parser.error(f"argument --scenario-file: {error}")
        n = reset_options["positions"].shape[0]
        if overrides.get("n_agents") not in (None, n):
            parser.error(f"argument --n-agents: {overrides['n_agents']} does not match the {n} vehicles "
                         f"of scenario file {namespace['scenario_file']!r}")
        overrides["n_agents"] = n
    try:
        config = EnvConfig(**overrides)
    except ValueError as error:
        parser.error(f"{_config_error_flag(str(error))}{error}")
    args = EvalArgs(config=config, **namespace)
    try:
        check_setup(args, reset_options)
    except (ValueError, FileNotFoundError) as error:
        parser.error(str(error))
    return args


# --- the evaluation -----------------------------------------------------------------------------

class PerEpisodePolicy(ArrayPolicy):
    """One policy per batch copy, so a stateful policy (``random``) gives each episode its own stream."""

    def __init__(self, policies: Sequence[ArrayPolicy]):
        self.policies = list(policies)

    def act_array(self, observations: np.ndarray) -> np.ndarray:
        return np.stack([p.act_array(o) for p, o in zip(self.policies, observations)])


def batch_policy(spec: str, config: EnvConfig, seeds: Sequence[int]) -> ArrayPolicy:
    """The policy for a batch of episodes: ``random`` gets one generator per episode, seeded with its seed."""
    if spec == "random":
        return PerEpisodePolicy([make_policy(spec, config, seed=s) for s in seeds])
    if spec not in SCRIPTED and Path(spec).is_dir():  # a ca-train --backend rllib run
        from train.rllib import RLlibPolicy

        return RLlibPolicy(spec, config.observation_size)
    return make_policy(spec, config, seed=seeds[0])


def _json_safe(value: Any) -> Any:
    """Non-finite floats become None (strict JSON); numpy scalars and arrays become Python values."""
    if isinstance(value, dict):
        return {str(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if isinstance(value, np.ndarray):
        return _json_safe(value.tolist())
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def first_episode_separations(result, config: EnvConfig) -> tuple[np.ndarray, np.ndarray]:
    """``(times (T+1,), pair distances (T+1, P))`` of the first episode of a recorded rollout."""
    return result.record.pair_distances(0)


def safety_claim(args: EvalArgs) -> str | None:
    """Why the robust law's safety claim does not hold under ``args``' link and options
    (:func:`shield.robust.compensated_claim`, with its condition 7 for the option ``separate_moving`` and the law
    ``robust-separating``: :func:`shield.separating.separating_claim`), or None where it holds or the law states none. The law is given the
    env's non-cooperative mask unless ``--shield-option non_cooperative`` names one (:meth:`Shield.for_config`); a
    vehicle either marks flies its nominal input, and only the ``zero`` policy makes them coast."""
    if args.shield not in ("robust", "robust-separating"):  # the laws whose claim compensated_claim states
        return None
    from shield.robust import compensated_claim
    from shield.separating import NAME as SEPARATING, separating_claim

    config, options = args.config, args.shield_options
    env_mask = config.non_cooperative_mask
    given = options.get("non_cooperative", tuple(env_mask) if not config.has_conditions else None)
    law_mask = np.zeros(config.n_agents, dtype=bool) if given is None else np.broadcast_to(
        np.asarray(given, dtype=bool), (config.n_agents,))
    conditions = dict(v_max=options.get("v_max"), non_cooperative=env_mask | law_mask,
                      treats_non_cooperative=bool(np.all(law_mask[env_mask])), coasting=args.policy == "zero",
                      ground=options.get("ground", "scene"))  # the plane the law keeps (condition 9)
    if args.shield == SEPARATING:  # its claim names condition 7 (shield.separating)
        return separating_claim(config, **conditions)
    return compensated_claim(config, separate_moving=bool(options.get("separate_moving", False)), **conditions)


def evaluate(args: EvalArgs, provenance: dict[str, Any] | None = None) -> dict[str, Any]:
    """Run ``args.episodes`` episodes in one batch and write the requested outputs.

    The JSON summary is written first, so a GIF or plot that fails or is interrupted
    leaves it behind. The plot and the GIF are drawn from the first episode as it was
    measured (the rollout's record), never from a re-run. Returns the summary: ``config``,
    ``policy``, ``shield`` (``law``, ``options``), ``seeds``, ``scenario_file``, ``metrics``
    (from :func:`train.rollout.rollout`), ``safety_claim`` (:func:`safety_claim`), ``episodes`` (one dict
    per seed), ``outputs`` and ``provenance`` (the command that made it, :func:`train.provenance.provenance`;
    default: this process's command line).
    """
    from train.rollout import rollout

    config = args.config
    reset_options = load_scenario_file(args.scenario_file) if args.scenario_file is not None else None
    check_setup(args, reset_options)
    seeds = args.seeds
    policy = batch_policy(args.policy, config, seeds)
    result = rollout(
        config, policy, seeds,
        law=args.shield, shield_options=args.shield_options,
        record=bool(args.plot or args.gif), record_regions=bool(args.gif),
        progress=args.progress and (config.max_steps > PROGRESS_MIN_STEPS
                                    or config.max_steps * config.n_agents * len(seeds) > PROGRESS_MIN_AGENT_STEPS),
        reset_options=reset_options,
    )
    summary: dict[str, Any] = {
        "config": config.to_dict(),
        "policy": args.policy,
        "shield": {"law": args.shield, "options": dict(args.shield_options)},
        "seeds": seeds,
        "scenario_file": args.scenario_file,
        "metrics": result.metrics,
        "safety_claim": safety_claim(args),  # None: the claim's conditions hold (or the law states none)
        "episodes": result.episodes,
        "outputs": {"json": args.json, "gif": args.gif, "plot": args.plot, "image": args.image},
        "provenance": provenance or made_by(),
    }
    summary = _json_safe(summary)
    if args.json:
        write_json(summary, args.json)
    title = f"{config.scenario} N={config.n_agents}, policy {args.policy}, shield {args.shield}, seed {seeds[0]}"
    if args.plot:
        from ca_env.rendering import plot_separation

        with cli.atomic_path(args.plot) as tmp:
            if config.n_agents <= DENSE_LIMIT:
                times, distances = first_episode_separations(result, config)
                plot_separation(times, distances, config.d_min, str(tmp), title=title)
            else:  # every pair's series would be N^2 / 2 columns: the close pairs and the minimum over all
                series = result.record.close_pair_distances(0)
                plot_separation(series["times"], series["distances"], config.d_min, str(tmp), title=title,
                                minimum=series["minimum"], total_pairs=series["total"])
    if args.image:
        from ca_env.rendering import save_swarm_still

        last = result.final_state
        with cli.atomic_path(args.image) as tmp:
            save_swarm_still(last["positions"], last["velocities"], last["active"], config.d_min, str(tmp),
                             title=f"{title}, after {last['steps']} steps of {config.dt:g} s", d_min_z=config.d_min_z)
    if args.gif:
        from ca_env.rendering import save_episode_gif

        steps = result.episodes[0]["steps"]
        with cli.atomic_path(args.gif) as tmp:
            save_episode_gif(result.record, config, str(tmp), copy=0, max_frames=GIF_MAX_FRAMES,
                             frame_every=max(2, math.ceil(steps / (GIF_MAX_FRAMES - 2))))
    return summary


def write_json(summary: dict[str, Any], path: str | Path) -> None:
    """The summary as strict JSON, written atomically (parent folders created)."""
    cli.atomic_write_text(path, json.dumps(summary, indent=2, allow_nan=False) + "\n")


def format_table(summary: dict[str, Any]) -> str:
    """A short human-readable report of a summary."""
    config, metrics = summary["config"], summary["metrics"]

    def number(value, digits=3):
        if value is None:
            return "-"
        return f"{value:.{digits}f}" if isinstance(value, float) else str(value)

    law = summary["shield"]["law"]
    options = summary["shield"]["options"]
    seeds = summary["seeds"]
    lines = [
        f"{config['scenario']}  N={config['n_agents']}  policy={summary['policy']}  "
        f"shield={law}{' ' + json.dumps(options) if options else ''}  "
        f"episodes={len(seeds)} (seeds {seeds[0]}..{seeds[-1]})",
        f"  violations (pair-steps < d_min={config['d_min']} m)  {metrics['violations']}",
        f"  violations / 1000 agent-steps        {number(metrics['violations_per_1000_agent_steps'])}",
        f"  episodes with a violation            {number(metrics['episodes_with_violation'])}",
        f"  min separation (m)                   {number(metrics['min_separation'])}",
        *([f"  below the ground (vehicle-samples)   {metrics['ground_violations']}",
           f"  lowest centre above the ground (m)   {number(metrics['min_altitude'])}"]
          if "ground_violations" in metrics else []),
        f"  goals reached                        {number(metrics['goals_reached'])}",
        f"  mean time to goal (s)                {number(metrics['mean_time_to_goal'], 2)}",
        f"  mean episode return                  {number(metrics['mean_return'], 2)}",
    ]
    if law != "none":
        lines += [
            f"  shield intervention rate             {number(metrics['intervention_rate'])}",
            f"  mean correction (m/s^2)              {number(metrics['mean_correction'])}",
        ]
    lines.append(f"  deadlocked vehicles                  {metrics['deadlocked']}")
    if metrics.get("timely_goals") is not None:
        lines.append(f"  timely goals (within 2x unshielded)  {number(metrics['timely_goals'])}")
    certified = metrics.get("certified_start")
    if certified is not None:
        reason = summary.get("safety_claim")  # the claim's conditions under the link (shield.robust.compensated_claim)
        lines.append("  certified start                      " + ("yes" if certified else
                     "NO: some start breaks the law's certified start condition"))
        lines.append("  safety claim                         " + (
            "holds (certified start, and its conditions hold under this link)" if certified and reason is None else
            "does not apply: " + "; ".join(([] if certified else ["the start is not certified"])
                                          + ([] if reason is None else [reason]))))
    lines.append("  seed   steps  violations  min_sep  goals  return")
    for e in summary["episodes"][:20]:
        lines.append(f"  {e['seed']:<6} {e['steps']:>5}  {e['violations']:>10}  {number(e['min_separation'], 2):>7}"
                     f"  {number(e['goals_reached'], 2):>5}  {number(e['mean_return'], 1):>6}")
    if len(summary["episodes"]) > 20:
        lines.append(f"  ... {len(summary['episodes']) - 20} more episodes in the JSON summary")
    for kind in ("json", "plot", "image", "gif"):
        if summary["outputs"].get(kind):
            lines.append(f"  wrote {kind}: {summary['outputs'][kind]}")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Console script ``ca-eval``. Exit codes: 0 ok, 2 bad arguments, 130 interrupted (SIGINT), 143 SIGTERM."""
    started = time.time()
    args = None
    try:
        with cli.SignalGuard("ca-eval"):
            args = parse_args(argv)
            summary = evaluate(args, made_by(argv, prog="ca-eval"))
    except KeyboardInterrupt as error:
        paths = (args.json, args.plot, args.image, args.gif) if args is not None else ()
        written = [p for p in paths if p and Path(p).exists() and Path(p).stat().st_mtime >= started - 1]
        print("\nca-eval: interrupted" + (f"; already written: {', '.join(written)}" if written else "; nothing written"),
              file=sys.stderr)
        return cli.exit_code(cli.interrupt_signum(error))
    except (ValueError, FileNotFoundError) as error:
        print(f"ca-eval: error: {error}", file=sys.stderr)
        return 2
    if args.setup_note:
        print(f"ca-eval: {args.setup_note}")
    print(format_table(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())
