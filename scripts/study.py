"""`make study`: the CPU reproduction study of U0 against OpenVLA, pi0.5 and GR00T N1.5.

    usim.collect -> train.py (every model) -> sim_eval.offline (APE) -> sim_eval (closed loop) -> report

    python scripts/study.py                              # preset=cpu (recipes/study/cpu.yaml)
    python scripts/study.py preset=micro out=/tmp/s      # the test-scale study
    python scripts/study.py train.steps=3000 models=[u0_tiny]   # any preset key, as a dotlist override
    python scripts/study.py preset=nav eval.mode.u0_tiny=ensemble   # a control loop other than the paper's
    python scripts/study.py stages=collect,train         # only some stages (the rest later)
    python scripts/study.py study=outputs/study/cpu-26fe4cc74e docs=docs/study/x   # an old folder's report

Like the demo, every stage is one of the project's own commands, run as a subprocess. A finished stage
is skipped (``stages.json`` records it with its time and machine load); an interrupted one resumes
(collection and evaluation from what they finished, training from its last checkpoint). Everything in
the preset except its ``run:`` section is the study's identity and is hashed into the folder name
(``<out>/<name>-<hash>/``), together with a fingerprint of the simulator's sources, so results of
different configs or simulators never mix. The dataset lives in ``<out>/data-<hash>/``, keyed by the
collection settings only, so studies that differ in training share it. The report (tables, charts,
summary.json) is written to ``<study>/report/`` and, with ``docs=docs/study``, copied there.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import resource
import shlex
import shutil
import signal
import subprocess
import sys
import time
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

ROOT = Path(__file__).resolve().parents[1]
PRESETS = ROOT / "recipes" / "study"
RECIPES = ROOT / "recipes" / "recipe"
LEROBOT_MODELS = ROOT / "recipes" / "lerobot"  # study rows trained by lerobot-train (e.g. lerobot_act)
STAGES = ("collect", "train", "offline", "eval", "report")
SIM_SOURCES = ("usim",)  # the simulator, whose code decides what data and trials are
MODEL_SOURCES = ("u0", "baselines")  # the models and their training loop
PILOT_LABELS = ROOT / "scripts" / "pilot_labels.py"  # relabels the data for a non-manual control mode
PILOT_LABELS_MARKER = "meta/control_mode.json"  # written last by pilot_labels.py: a complete relabelling


class StudyError(RuntimeError):
    """A bad preset, a missing input or a failed stage: the message names the stage and how to resume."""


# --- config ---------------------------------------------------------------------------------------


def available_presets() -> list[str]:
    return sorted(p.stem for p in PRESETS.glob("*.yaml"))


def available_recipes() -> list[str]:
    return sorted(p.stem for p in RECIPES.glob("*.yaml"))


def available_lerobot() -> list[str]:
    return sorted(p.stem for p in LEROBOT_MODELS.glob("*.yaml"))


def available_models() -> list[str]:
    """What ``models:`` may name: the project's recipes and the lerobot rows (recipes/lerobot/)."""
    return sorted({*available_recipes(), *available_lerobot()})


def is_lerobot(model: str) -> bool:
    return (LEROBOT_MODELS / f"{model}.yaml").is_file() and not (RECIPES / f"{model}.yaml").is_file()


def lerobot_spec(model: str) -> dict[str, Any]:
    """``recipes/lerobot/<model>.yaml``: ``policy_type`` and the lerobot-train ``args`` of that row."""
    spec = OmegaConf.to_container(OmegaConf.load(LEROBOT_MODELS / f"{model}.yaml"), resolve=True)
    if not isinstance(spec, dict) or not isinstance(spec.get("policy_type"), str):
        raise StudyError(f"stage config: recipes/lerobot/{model}.yaml needs a policy_type (e.g. act)")
    args = spec.get("args") or []
    bad = [a for a in args if not str(a).startswith("--")]
    if bad:
        raise StudyError(f"stage config: recipes/lerobot/{model}.yaml args must be --key=value, got {bad}")
    return {"policy_type": spec["policy_type"], "args": [str(a) for a in args]}


def _load_yaml(name: str, seen: tuple[str, ...] = ()) -> DictConfig:
    path = PRESETS / f"{name}.yaml"
    if not path.is_file():
        raise StudyError(f"stage config: unknown study preset {name!r}; valid: {available_presets()}")
    cfg = OmegaConf.load(path)
    parent = cfg.pop("defaults", None)
    if parent is None:
        return cfg
    if parent in seen:
        raise StudyError(f"stage config: preset {name!r} inherits from itself via {seen}")
    base = _load_yaml(str(parent), (*seen, name))
    return OmegaConf.merge(base, cfg)


def load_study(preset: str, overrides: list[str]) -> DictConfig:
    """The preset (after its ``defaults:`` parent) with ``key=value`` overrides; unknown keys refused."""
    cfg = _load_yaml(preset)
    OmegaConf.set_struct(cfg, True)
    for open_map in (cfg.eval.execute_steps, cfg.eval.mode, cfg.train.per_model):  # keyed by recipe
        OmegaConf.set_struct(open_map, False)
    try:
        cfg = OmegaConf.merge(cfg, OmegaConf.from_dotlist(overrides))
    except OmegaConfBaseException as err:
        keys = sorted(OmegaConf.to_container(cfg))
        raise StudyError(f"stage config: {str(err).splitlines()[0]}; top-level keys: {keys}") from None
    unknown = [m for m in cfg.models if m not in available_models()]
    if unknown:
        raise StudyError(
            f"stage config: unknown recipe(s) {unknown} in models; valid: {available_recipes()} "
            f"(recipes/recipe/) and lerobot rows {available_lerobot()} (recipes/lerobot/)"
        )
    if len(set(cfg.models)) != len(cfg.models):
        raise StudyError(f"stage config: models lists a model twice: {list(cfg.models)}")
    if cfg.budget.model is not None and cfg.budget.model not in cfg.models:
        raise StudyError(
            f"stage config: budget.model={cfg.budget.model!r} is not in models {list(cfg.models)}"
        )
    if cfg.budget.model is not None and is_lerobot(cfg.budget.model):
        raise StudyError(
            f"stage config: budget.model={cfg.budget.model!r} is a lerobot row; the budget curve needs a "
            "train.py recipe (its stop/resume snapshots)"
        )
    lerobot_eval = [m for m in cfg.eval.execute_steps if is_lerobot(m)]
    if lerobot_eval:
        raise StudyError(
            f"stage config: eval.execute_steps names lerobot row(s) {lerobot_eval}: lerobot policies play "
            "their own n_action_steps (set --policy.n_action_steps in train.per_model or recipes/lerobot/)"
        )
    for model in cfg.models:
        if is_lerobot(model):
            lerobot_spec(model)  # a broken spec fails here, before any stage
            bad = [a for a in cfg.train.per_model.get(model, []) if not str(a).startswith("--")]
            if bad:
                raise StudyError(
                    f"stage config: train.per_model.{model} takes lerobot-train options (--key=value), "
                    f"got {bad}"
                )
    # Per-model settings name known models; one not in this study's list is unused (a preset inherits
    # its parent's settings for the parent's models: micro's two models under cpu's four chunk players).
    for section in ("train.per_model", "eval.execute_steps", "eval.mode"):
        bad = [m for m in OmegaConf.select(cfg, section) if m not in available_models()]
        if bad:
            raise StudyError(
                f"stage config: {section} names {bad}, not a study model; valid: {available_models()}"
            )
    check_eval_modes(cfg)
    from usim.robot.control_modes import CONTROL_MODES as VEHICLE_MODES

    if cfg.control_mode not in VEHICLE_MODES:
        raise StudyError(
            f"stage config: control_mode={cfg.control_mode!r} is unknown; valid: {', '.join(VEHICLE_MODES)}"
        )
    return cfg


def check_eval_modes(cfg: DictConfig) -> None:
    """``eval.mode`` values are sim_eval's loops; ``execute_steps`` only where the loop is ``chunk``."""
    from sim_eval.config import CONTROL_MODES

    valid = ("auto", *CONTROL_MODES)
    for model, mode in cfg.eval.mode.items():
        if mode not in valid:
            raise StudyError(
                f"stage config: eval.mode.{model}={mode!r} is unknown; valid: {', '.join(valid)}"
            )
        if mode not in ("auto", "chunk") and cfg.eval.execute_steps.get(model):
            raise StudyError(
                f"stage config: eval.execute_steps.{model} applies to chunk mode only, but eval.mode.{model}="
                f"{mode}; drop one of them (eval.execute_steps.{model}=0 is the policy's own)"
            )
    coeff = cfg.eval.ensemble_coeff
    if not isinstance(coeff, int | float) or isinstance(coeff, bool) or not math.isfinite(coeff):
        raise StudyError(f"stage config: eval.ensemble_coeff must be a finite number, got {coeff!r}")


def _files_digest(paths: list[Path]) -> str:
    h = hashlib.sha256()
    for path in paths:
        h.update(str(path.relative_to(ROOT) if path.is_relative_to(ROOT) else path.name).encode())
        if path.suffix == ".yaml":  # what the file says, not how: a comment edit keeps the fingerprint
            h.update(json.dumps(OmegaConf.to_container(OmegaConf.load(path)), sort_keys=True).encode())
        else:
            h.update(path.read_bytes())
    return h.hexdigest()[:12]


def engine_version() -> str:
    """The installed MuJoCo's version (``mujoco>=3.3,<5`` lets a fresh install resolve another release)."""
    from importlib.metadata import version

    return version("mujoco")


def sim_fingerprint(engine: bool = True) -> str:
    """Hash of the simulator's source and asset files, plus the physics engine's version: data and trials
    depend on both (MuJoCo 4.1.0 and 4.2.0 replay the same grasping seed along different contact paths).
    ``engine=False`` is the key of study folders made before 2026-12-24 (``run.legacy_sim_key``)."""
    suffixes = (".py", ".xml", ".json", ".yaml", ".stl", ".obj", ".png")
    files = [p for pkg in SIM_SOURCES for p in sorted((ROOT / pkg).rglob("*")) if p.is_file()]
    sources = _files_digest([p for p in files if p.suffix in suffixes])
    return f"{sources}+mujoco-{engine_version()}" if engine else sources


def recipe_chain(model: str) -> list[Path]:
    """The recipe file and the recipes it inherits from (``defaults:``), nearest first."""
    chain, name = [], model
    while name and (RECIPES / f"{name}.yaml").is_file() and RECIPES / f"{name}.yaml" not in chain:
        chain.append(RECIPES / f"{name}.yaml")
        parents = [d for d in (OmegaConf.load(chain[-1]).get("defaults") or []) if isinstance(d, str)]
        name = next((d for d in parents if d != "_self_"), None)
    return chain


def model_fingerprint(model: str) -> str:
    """Hash of what decides a model's weights besides the data: its recipe chain, the base config and the
    model and training code (u0/, baselines/, train.py). A changed recipe or model retrains; it never
    reuses a checkpoint trained by other code."""
    code = [p for pkg in MODEL_SOURCES for p in sorted((ROOT / pkg).rglob("*.py"))]
    return _files_digest([*recipe_chain(model), RECIPES.parent / "config.yaml", ROOT / "train.py", *code])


def _digest(obj: Any) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True).encode()).hexdigest()[:10]


def identity(cfg: DictConfig, sim: str) -> dict[str, Any]:
    plain = OmegaConf.to_container(cfg, resolve=True)
    plain.pop("run", None)
    # Loop options that change nothing stay out of the hash, so studies made before they existed keep
    # their folders: no eval.mode override, and the coefficient unless some model is ensembled.
    ev = plain.get("eval", {})
    if not ev.get("mode"):
        ev.pop("mode", None)
    if "ensemble" not in (ev.get("mode") or {}).values():
        ev.pop("ensemble_coeff", None)
    if plain.get("control_mode") == "manual":  # the paper's vehicle: presets hash as before the key
        plain.pop("control_mode")
    ident = {"study": plain, "sim": sim}
    lerobot = {m: lerobot_spec(m) for m in cfg.models if is_lerobot(m)}
    if lerobot:  # a lerobot row's training options are part of what the study is (only when present,
        ident["lerobot"] = lerobot  # so studies without one keep their folder)
    return ident


def policy_data(data: Path, control_mode: str) -> Path:
    """The dataset the models learn from: the collected one, or its relabelling for a control mode (keyed
    by the relabelling script too, so an edit of it relabels afresh)."""
    if control_mode == "manual":
        return data
    return data.with_name(f"{data.name}-{control_mode}-{_files_digest([PILOT_LABELS])[:6]}")


def data_identity(cfg: DictConfig, sim: str) -> dict[str, Any]:
    return {
        "collect": OmegaConf.to_container(cfg.collect, resolve=True),
        "image_size": cfg.image_size,
        "sim": sim,
    }


# --- stages ---------------------------------------------------------------------------------------


def git_commit() -> str:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True
        )
        dirty = subprocess.run(["git", "status", "--porcelain"], cwd=ROOT, capture_output=True, text=True)
        return out.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "")
    except OSError:
        return "unknown"


class Study:
    """One study folder: its identity, stage records and the commands that fill it."""

    def __init__(self, cfg: DictConfig, out: Path, argv: list[str], log=print):
        self.cfg, self.argv, self.log = cfg, argv, log
        legacy = bool(cfg.run.get("legacy_sim_key", False))
        sim = sim_fingerprint(engine=not legacy)
        if legacy:
            log(
                "warning: run.legacy_sim_key=true keys this study by the simulator's sources alone; its "
                f"data and trials are taken to come from the installed MuJoCo {engine_version()}"
            )
        self.ident = identity(cfg, sim)
        self.out = Path(out)
        self.dir = Path(out) / f"{cfg.name}-{_digest(self.ident)}"
        self.data = Path(out) / f"data-{_digest(data_identity(cfg, sim))}"
        self.policy_data = policy_data(self.data, cfg.control_mode)
        self.stages_file = self.dir / "stages.json"
        # Each model's code fingerprint is taken once per driver run (when its first stage needs it), so an
        # edit of u0/ while a model trains cannot send its offline and eval stages to another folder.
        self._fingerprints: dict[str, str] = {}
        self.dir.mkdir(parents=True, exist_ok=True)
        study_file = self.dir / "study.json"
        if study_file.exists() and json.loads(study_file.read_text())["identity"] != self.ident:
            raise StudyError(f"stage config: {self.dir} holds a study with another identity; remove it")
        _write_json(study_file, {"identity": self.ident, "data": str(self.data)})
        (self.dir / "logs").mkdir(exist_ok=True)

    @classmethod
    def from_folder(cls, folder: Path, argv: list[str], log=print) -> Study:
        """The study a folder holds, rebuilt from its own ``study.json`` rather than from today's presets
        (which may have moved on since it ran), for its report; ``run:`` takes the ``cpu`` preset's."""
        study_file = Path(folder) / "study.json"
        if not study_file.is_file():
            raise StudyError(f"stage report: {folder} holds no study (no study.json)")
        meta = json.loads(study_file.read_text())
        self = cls.__new__(cls)
        self.cfg = OmegaConf.create(meta["identity"]["study"])
        self.cfg.run = load_study("cpu", []).run
        self.cfg.eval.setdefault("mode", {})
        self.argv, self.log, self.ident = argv, log, meta["identity"]
        self.dir = Path(folder).resolve()
        self.out, self.data = self.dir.parent, Path(meta["data"])
        self.cfg.setdefault("control_mode", "manual")
        self.policy_data = policy_data(self.data, self.cfg.control_mode)
        self.stages_file = self.dir / "stages.json"
        self._fingerprints = {}
        return self

    # records ----------------------------------------------------------------------------------------
    def records(self) -> dict[str, Any]:
        return json.loads(self.stages_file.read_text()) if self.stages_file.exists() else {}

    def done(self, stage: str) -> bool:
        return bool(self.records().get(stage, {}).get("done"))

    def _record(
        self,
        stage: str,
        seconds: float,
        load: tuple[float, float],
        done: bool,
        cmd: str,
        cpu: float = 0.0,
        interrupted: bool = False,
    ) -> None:
        recs = self.records()
        rec = recs.setdefault(stage, {"seconds": 0.0, "sessions": []})
        rec["seconds"] += seconds
        rec["cpu_s"] = round(rec.get("cpu_s", 0.0) + cpu, 1)
        session = {
            "seconds": round(seconds, 1),
            "cpu_s": round(cpu, 1),  # user + system of the command and its workers: load-independent
            "load_start": load[0],
            "load_end": load[1],
            "command": cmd,
        }
        if interrupted:
            session["interrupted"] = True
        rec["sessions"].append(session)
        rec["done"] = done
        rec["finished"] = datetime.now(UTC).isoformat(timespec="seconds") if done else None
        _write_json(self.stages_file, recs, sort_keys=False)  # in the order the stages ran
        if stage.startswith("train/"):  # kept with the shared run too, for studies that reuse it
            model = stage.split("/", 1)[1].split("@", 1)[0]
            shared = self.train_dir(model) / "study_sessions.json"
            old = json.loads(shared.read_text()) if shared.exists() else {}
            old[stage] = rec
            _write_json(shared, old, sort_keys=False)

    def resume_hint(self) -> str:
        return "python scripts/study.py " + " ".join(shlex.quote(a) for a in self.argv)

    def run(self, stage: str, args: list[str], done: bool = True) -> None:
        """One project command as a subprocess, its output teed to ``logs/<stage>.log``."""
        env = dict(os.environ)
        env.setdefault("MUJOCO_GL", "egl")
        env.setdefault("WANDB_MODE", "offline")
        env.setdefault("HF_HUB_OFFLINE", "1")
        env["PYTHONPATH"] = os.pathsep.join([str(ROOT), *filter(None, [env.get("PYTHONPATH")])])
        threads = 0
        if stage.startswith(("eval/", "offline/")):
            # one in-process policy on shared cores: torch's all-core default oversubscribes them
            threads = int(self.cfg.run.eval_threads)
        elif stage.startswith("train/") and is_lerobot(stage.split("/", 1)[1].split("@", 1)[0]):
            threads = int(self.cfg.run.train_threads)  # lerobot-train has no thread option of its own
        if threads:
            for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS"):
                env[var] = str(threads)
        cmd = [sys.executable, *args]
        if self.cfg.run.nice:
            cmd = ["nice", "-n", str(int(self.cfg.run.nice)), *cmd]
        text = command_text(args)
        self.log(f"\n=== {stage}: {text}")
        logfile = self.dir / "logs" / f"{stage.replace('/', '_')}.log"
        load0, t0, cpu0 = os.getloadavg()[0], time.perf_counter(), _children_cpu()
        with open(logfile, "a") as fh:
            fh.write(f"\n$ {text}\n")
            fh.flush()
            proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
            assert proc.stdout is not None
            try:
                for line in iter(proc.stdout.readline, b""):
                    fh.write(line.decode(errors="replace"))
                    fh.flush()
                    if self.cfg.run.echo:
                        sys.stdout.write(line.decode(errors="replace"))
                        sys.stdout.flush()
                rc = proc.wait()
            except (KeyboardInterrupt, SystemExit):
                # Stopped from outside (Ctrl-C, kill): stop the command too, so no orphan keeps writing, and
                # keep this session's time, so the stage's total stays whole when it resumes.
                proc.terminate()
                try:
                    proc.wait(timeout=60)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait()
                seconds, cpu = time.perf_counter() - t0, _children_cpu() - cpu0
                fh.write(f"\n[study] interrupted after {seconds:.0f} s\n")
                load = (load0, os.getloadavg()[0])
                self._record(stage, seconds, load, False, text, cpu, interrupted=True)
                raise
        seconds, cpu = time.perf_counter() - t0, _children_cpu() - cpu0
        if rc != 0:
            self._record(stage, seconds, (load0, os.getloadavg()[0]), False, text, cpu)
            raise StudyError(
                f"stage {stage} failed (exit {rc}); its log: {logfile}. Fix the cause and resume with "
                f"`{self.resume_hint()}` (finished stages are skipped, this one continues where it stopped)"
            )
        self._record(stage, seconds, (load0, os.getloadavg()[0]), done, text, cpu)
        self.log(f"=== {stage} done in {seconds:.0f} s ({cpu:.0f} s CPU)")

    def adopt(self, stage: str, args: list[str], out: Path, marker: str) -> bool:
        """Take a stage's results from a sibling study folder where the very same command (but for its
        ``out=``) finished on the same simulator and data, instead of running it again: a lever on one
        model's evaluation then re-runs that model's stages only. A stage started here resumes here."""
        if stage in self.records() or out.exists():
            return False
        want = _without_out(args)
        for study_file in sorted(self.out.glob("*/study.json")):
            folder = study_file.parent
            if folder == self.dir:
                continue
            try:
                meta = json.loads(study_file.read_text())
                rec = json.loads((folder / "stages.json").read_text()).get(stage)
            except (OSError, ValueError):
                continue
            if meta.get("data") != str(self.data) or meta["identity"].get("sim") != self.ident["sim"]:
                continue
            if not rec or not rec.get("done") or not rec.get("sessions"):
                continue
            if any(_without_out(shlex.split(s["command"])[1:]) != want for s in rec["sessions"]):
                continue
            src = folder / out.relative_to(self.dir)
            if not (src / marker).exists():
                continue
            tmp = out.with_name(f".{out.name}.adopting")  # never a half-copied results folder
            shutil.rmtree(tmp, ignore_errors=True)
            shutil.copytree(src, tmp)
            os.replace(tmp, out)
            recs = self.records()
            recs[stage] = {**rec, "adopted_from": folder.name}
            _write_json(self.stages_file, recs, sort_keys=False)
            self.log(f"=== {stage}: adopted from {folder.name} (the same command, simulator and data)")
            return True
        return False

    # stages ------------------------------------------------------------------------------------------
    def collect(self) -> None:
        complete = (self.data / "meta" / "split.json").exists() and (self.data / "README.md").exists()
        if complete:
            self.log(f"=== collect: {self.data} is complete, skipped")
            if not self.done("collect"):
                self._record("collect", 0.0, (os.getloadavg()[0],) * 2, True, "(shared dataset)")
            self.relabel()
            return
        c = self.cfg.collect
        args = [
            "-m",
            "usim.collect",
            f"preset={c.preset}",
            f"out={self.data}",
            f"image_size={self.cfg.image_size}",
        ]
        args += [f"workers={self.cfg.run.workers}", f"test_fraction={c.test_fraction}", "progress=false"]
        if c.tasks:
            args.append(f"tasks=[{','.join(c.tasks)}]")
        if c.episodes:
            args.append(f"episodes={c.episodes}")
        if c.max_duration_s:
            args.append(f"max_duration_s={c.max_duration_s}")
        if self.data.exists():
            args.append("resume=true")
        _write_json(self.data.with_name(self.data.name + ".json"), data_identity(self.cfg, self.ident["sim"]))
        self.run("collect", args)
        self.relabel()

    def relabel(self) -> None:
        """Part of the collect stage in a non-manual control mode: the collected thruster commands become
        the pilot commands of that mode (``scripts/pilot_labels.py``) in
        ``data-<key>-<mode>-<script hash>/``, which every model trains and is scored offline on. The
        collection itself is shared with the manual studies; the relabelled copy is written whole or not
        at all."""
        if self.policy_data == self.data or (self.policy_data / PILOT_LABELS_MARKER).exists():
            return
        args = [str(PILOT_LABELS), str(self.data), str(self.policy_data)]
        self.run(f"collect/{self.cfg.control_mode}", args)

    def _require_data(self, stage: str) -> None:
        for data in dict.fromkeys((self.data, self.policy_data)):
            if not (data / "meta" / "split.json").exists():
                raise StudyError(
                    f"stage {stage}: dataset {data} is missing or incomplete; run the collect stage first "
                    f"(`{self.resume_hint()}`, or with stages=collect)"
                )

    def train_dir(self, model: str) -> Path:
        """Keyed by what decides the weights only (data, seed, budget, overrides), so studies that differ
        in evaluation alone (e.g. actions per inference) share the trained models."""
        t = self.cfg.train
        key = {
            "data": self.policy_data.name,
            "seed": self.cfg.seed,
            "steps": t.steps,
            "batch_size": t.batch_size,
            "overrides": list(t.overrides),
            "per_model": list(t.per_model.get(model, [])),
            "code": self._fingerprints.setdefault(model, model_fingerprint(model)),
        }
        if is_lerobot(model):  # train.overrides are train.py keys: they do not reach lerobot-train
            from importlib.metadata import version

            key["overrides"] = []
            key["lerobot"] = lerobot_spec(model)
            # what decides its weights is lerobot's code and its spec, not u0/baselines/train.py
            key["code"] = {
                "lerobot": version("lerobot"),
                "spec": _files_digest([LEROBOT_MODELS / f"{model}.yaml"]),
            }
        return self.out / "train" / f"{model}-{_digest(key)}"

    def lerobot_run(self, model: str) -> Path:
        """lerobot-train's own output_dir (it refuses an existing one unless resuming)."""
        return self.train_dir(model) / "lerobot"

    def policy_dir(self, model: str) -> Path:
        if is_lerobot(model):  # the final step's checkpoint, not `last` (that one may be mid-training)
            steps = int(self.cfg.train.steps)
            step_id = f"{steps:0{max(6, len(str(steps)))}d}"  # lerobot's get_step_identifier
            return self.lerobot_run(model) / "checkpoints" / step_id / "pretrained_model"
        return self.train_dir(model) / "pretrained_model"

    def policy_spec(self, model: str, policy: Path) -> str:
        """What sim_eval's ``policy=`` takes for this model's folder."""
        return f"lerobot:{policy}" if is_lerobot(model) else str(policy)

    def budget_points(self) -> list[int]:
        steps = int(self.cfg.train.steps)
        return sorted({max(1, round(f * steps)) for f in self.cfg.budget.fractions})

    def budget_policy(self, model: str, step: int) -> Path:
        if step == int(self.cfg.train.steps):
            return self.policy_dir(model)
        return self.train_dir(model) / "budget" / f"step_{step:06d}" / "pretrained_model"

    def _train_args(self, model: str, stop_at: int | None) -> list[str]:
        t = self.cfg.train
        run_dir = self.train_dir(model)
        args = [
            "train.py",
            f"recipe={model}",
            f"data.root={self.policy_data}",
            f"output_dir={run_dir}",
            f"seed={self.cfg.seed}",
            f"train.steps={t.steps}",
            f"train.batch_size={t.batch_size}",
            f"train.save_every={max(1, min(500, int(t.steps) // 4))}",
            "train.keep_last=2",
            "train.progress=false",
            f"train.cpu_threads={self.cfg.run.train_threads}",
            "eval.enabled=false",  # the offline APE is its own stage, through sim_eval.offline
            "data.num_workers=0",
            "data.frame_cache=true",  # decode once, not every epoch (docs/study/speed.md)
            "logger=none",
            *t.overrides,
            *t.per_model.get(model, []),
        ]
        if stop_at is not None:
            args.append(f"train.stop_at_step={stop_at}")
        if any((run_dir / "checkpoints").glob("step_*")):
            args.append("resume=true")
        return args

    def lerobot_data(self) -> Path:
        """The study's dataset as lerobot-train should read it: the same files (symlinks), but
        ``meta/stats.json`` from the train split alone (``u0.training.data.split_stats``). lerobot-train fits
        its normaliser on ``stats.json``, which lerobot writes over every episode, test split included;
        every train.py model is fitted on the train split's stats, so the lerobot row is too."""
        data = self.policy_data
        view = data.with_name(data.name + "-lerobot")
        if (view / "meta" / "stats.json").exists():
            return view
        from u0.training.data import split_stats

        tmp = view.with_name(view.name + ".tmp")
        for stale in (tmp, view):  # a half-built view (no stats.json) is rebuilt
            shutil.rmtree(stale, ignore_errors=True)
        (tmp / "meta").mkdir(parents=True)
        for entry in data.iterdir():
            if entry.name != "meta":
                (tmp / entry.name).symlink_to(entry.resolve())
        for entry in (data / "meta").iterdir():
            if entry.name != "stats.json":
                (tmp / "meta" / entry.name).symlink_to(entry.resolve())
        stats = {
            feature: {k: np.asarray(v).tolist() for k, v in values.items()}
            for feature, values in split_stats(data, "train").items()
        }
        (tmp / "meta" / "stats.json").write_text(json.dumps(stats, indent=2))
        os.replace(tmp, view)
        return view

    def _lerobot_train_args(self, model: str) -> list[str]:
        """``lerobot-train`` on the study's train split, with its steps, batch size and seed; a run with a
        checkpoint resumes from its last one (``--resume`` reads the rest from that checkpoint's config)."""
        run = self.lerobot_run(model)
        last = run / "checkpoints" / "last" / "pretrained_model" / "train_config.json"
        # data loader processes: how to run, not what (lerobot's sampler draws the batches in the main
        # process), so a resumed run may take another number than the one it started with
        workers = f"--num_workers={int(self.cfg.run.get('lerobot_workers', 0))}"
        if last.exists():
            return ["-m", "lerobot.scripts.lerobot_train", "--resume=true", f"--config_path={last}", workers]
        if run.exists():  # started but never checkpointed: lerobot-train refuses an existing output_dir
            shutil.rmtree(run)
        from lerobot_env_usim.split import split_episodes

        t, spec = self.cfg.train, lerobot_spec(model)
        steps = int(t.steps)
        return [
            "-m",
            "lerobot.scripts.lerobot_train",
            "--dataset.repo_id=local/usim",  # only a name: the data is read from --dataset.root
            f"--dataset.root={self.lerobot_data()}",
            "--dataset.episodes=[" + ",".join(map(str, split_episodes(self.policy_data, "train"))) + "]",
            f"--policy.type={spec['policy_type']}",
            "--policy.device=cpu",
            "--policy.push_to_hub=false",
            "--wandb.enable=false",
            workers,
            f"--steps={steps}",
            f"--batch_size={int(t.batch_size)}",
            f"--seed={int(self.cfg.seed)}",
            f"--save_freq={max(1, min(500, steps // 4))}",
            f"--log_freq={max(1, min(200, steps // 4))}",
            f"--output_dir={run}",
            *spec["args"],
            *[str(a) for a in t.per_model.get(model, [])],
        ]

    def _prune_lerobot(self, model: str, keep: int = 2) -> None:
        """lerobot-train keeps every checkpoint (~200 MB each for lerobot_act): keep the last ``keep``,
        like train.py's ``keep_last=2``."""
        root = self.lerobot_run(model) / "checkpoints"
        steps = sorted(p for p in root.iterdir() if p.name.isdigit() and not p.is_symlink())
        for old in steps[:-keep]:
            shutil.rmtree(old)

    def train(self, model: str) -> None:
        stage = f"train/{model}"
        self._require_data(stage)
        if is_lerobot(model):
            if (self.policy_dir(model) / "model.safetensors").exists():
                self.log(f"=== {stage}: {self.policy_dir(model)} exists, skipped")
                self._adopt_train_records(model, stage)
                return
            self.run(stage, self._lerobot_train_args(model))
            self._prune_lerobot(model)
            return
        if model == self.cfg.budget.model:
            for step in [p for p in self.budget_points() if p < int(self.cfg.train.steps)]:
                snap = self.budget_policy(model, step)
                if (snap / "model.safetensors").exists():
                    continue
                ckpt = self.train_dir(model) / "checkpoints" / f"step_{step:06d}" / "pretrained_model"
                if not ckpt.exists():
                    if (self.policy_dir(model) / "model.safetensors").exists():
                        raise StudyError(
                            f"stage {stage}: budget point {step} was never snapshotted and training is past "
                            f"it; remove {self.train_dir(model)} and resume with `{self.resume_hint()}`"
                        )
                    self.run(f"{stage}@{step}", self._train_args(model, stop_at=step))
                shutil.copytree(ckpt, snap.with_name(".tmp"), dirs_exist_ok=True)
                os.replace(snap.with_name(".tmp"), snap)
        if (self.policy_dir(model) / "model.safetensors").exists():
            self.log(f"=== {stage}: {self.policy_dir(model)} exists, skipped")
            self._adopt_train_records(model, stage)
            return
        self.run(stage, self._train_args(model, stop_at=None))

    def _adopt_train_records(self, model: str, stage: str) -> None:
        if not self.done(stage):  # trained for another study: take over its time records
            shared = self.train_dir(model) / "study_sessions.json"
            recs = self.records()
            recs.update(json.loads(shared.read_text()) if shared.exists() else {})
            recs.setdefault(stage, {"seconds": 0.0, "sessions": [], "done": True, "finished": None})
            _write_json(self.stages_file, recs, sort_keys=False)

    def _require_policy(self, stage: str, policy: Path) -> None:
        if not (policy / "model.safetensors").exists():
            raise StudyError(
                f"stage {stage}: trained policy {policy} is missing; run its train stage first "
                f"(`{self.resume_hint()}`)"
            )

    def offline(self, model: str, policy: Path | None = None, tag: str = "") -> None:
        policy = policy or self.policy_dir(model)
        stage = f"offline/{model}{tag}"
        out = self.dir / "offline" / f"{model}{tag}"
        if self.done(stage) and (out / "offline.json").exists():
            self.log(f"=== {stage}: done, skipped")
            return
        self._require_data(stage)
        self._require_policy(stage, policy)
        o = self.cfg.offline
        spec = self.policy_spec(model, policy)
        args = ["-m", "sim_eval.offline", f"policy={spec}", f"data.root={self.policy_data}", "split=test"]
        args += [f"out={out}", f"frame_stride={o.frame_stride}", f"max_frames={o.max_frames}"]
        if not self.adopt(stage, args, out, "offline.json"):
            self.run(stage, args)

    def evaluate(
        self, model: str, policy: Path | None = None, tag: str = "", trials: int | None = None
    ) -> None:
        policy = policy or self.policy_dir(model)
        stage = f"eval/{model}{tag}"
        if self.done(stage):
            self.log(f"=== {stage}: done, skipped")
            return
        self._require_policy(stage, policy)
        e, r = self.cfg.eval, self.cfg.run
        spec = self.policy_spec(model, policy)
        args = ["-m", "sim_eval", f"policy={spec}", f"tasks={e.tasks}", f"trials={trials or e.trials}"]
        args += [f"workers={r.workers}", f"env.image_size={self.cfg.image_size}", f"videos={r.videos}"]
        out = self.dir / "eval" / f"{model}{tag}"
        args += [f"max_steps={e.max_steps}", f"out={out}"]
        if self.cfg.control_mode != "manual":  # the vehicle its labels were made for
            args.append(f"env.control_mode={self.cfg.control_mode}")
        if e.execute_steps.get(model):  # 0 or null: the policy's own (all of its chunk)
            args.append(f"execute_steps={e.execute_steps[model]}")
        if model in e.mode:
            args.append(f"mode={e.mode[model]}")
            if e.mode[model] == "ensemble":
                args.append(f"ensemble_coeff={e.ensemble_coeff}")
        if not self.adopt(stage, args, out, "summary.json"):
            self.run(stage, args)

    def budget(self) -> None:
        model = self.cfg.budget.model
        if model is None:
            return
        for step in self.budget_points():
            if step == int(self.cfg.train.steps):
                continue  # the final point is the model's main offline + eval
            tag = f"@{step}"
            self.offline(model, self.budget_policy(model, step), tag)
            self.evaluate(model, self.budget_policy(model, step), tag, trials=int(self.cfg.budget.trials))


def command_text(args: list[str]) -> str:
    """How a stage's command is logged and recorded in ``stages.json``."""
    return " ".join(shlex.quote(c) for c in [Path(sys.executable).name, *args])


def _without_out(args: list[str]) -> list[str]:
    return [a for a in args if not a.startswith("out=")]


def _children_cpu() -> float:
    """User + system seconds of this process's finished children (and theirs, once reaped)."""
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def _write_json(path: Path, obj: Any, sort_keys: bool = True) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(obj, indent=2, sort_keys=sort_keys) + "\n")
    os.replace(tmp, path)


def run_study(argv: list[str], log=print) -> Path:
    """``argv``: ``preset=`` ``out=`` ``docs=`` ``stages=`` and preset overrides; returns the study folder."""
    opts = {
        "preset": "cpu",
        "out": str(ROOT / "outputs" / "study"),
        "docs": "",
        "stages": ",".join(STAGES),
        "study": "",  # an existing study folder: its report, from its own study.json
    }
    rest = []
    for arg in argv:
        if "=" not in arg:
            raise StudyError(f"stage config: arguments are key=value, got {arg!r}")
        key, value = arg.split("=", 1)
        if key in opts:
            opts[key] = value
        else:
            rest.append(arg)
    stages = [s for s in opts["stages"].split(",") if s]
    unknown = [s for s in stages if s not in STAGES]
    if unknown:
        raise StudyError(f"stage config: unknown stage(s) {unknown}; valid: {list(STAGES)}")
    if opts["study"]:
        if rest or any(a.startswith("preset=") for a in argv) or stages not in (list(STAGES), ["report"]):
            raise StudyError(
                "stage config: study=<folder> writes that folder's report only; it takes docs= and "
                f"stages=report, got {[a for a in argv if not a.startswith(('study=', 'docs='))]}"
            )
        stages = ["report"]
        study = Study.from_folder(Path(opts["study"]), ["stages=report", *argv], log)
        cfg = study.cfg
    else:
        cfg = load_study(opts["preset"], rest)
        study = Study(cfg, Path(opts["out"]), argv, log)
    log(f"study {study.dir} (data {study.data})")
    t0 = time.perf_counter()
    if "collect" in stages:
        study.collect()
    for model in cfg.models:
        if "train" in stages:
            study.train(model)
        if "offline" in stages:
            study.offline(model)
        if "eval" in stages:
            study.evaluate(model)
        # the budget curve right after its model, so a study spread over sittings has it early
        if model == cfg.budget.model and "offline" in stages and "eval" in stages:
            study.budget()
    if "report" in stages:
        from study_report import write_report

        report = write_report(study)
        if opts["docs"]:
            docs = Path(opts["docs"])
            docs.mkdir(parents=True, exist_ok=True)
            for f in report.iterdir():
                shutil.copy2(f, docs / f.name)
            log(f"report copied to {docs}")
    log(f"study done in {time.perf_counter() - t0:.0f} s this sitting: {study.dir}")
    return study.dir


def exit_on_sigterm() -> None:
    """``kill`` raises SystemExit in the driver (Python's default would end it at once), so the running
    stage's command is stopped with it and the session's time is recorded (``Study.run``)."""

    def _stop(signum, frame):
        raise SystemExit(128 + signum)

    signal.signal(signal.SIGTERM, _stop)


def main() -> int:
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    exit_on_sigterm()
    try:
        run_study(sys.argv[1:])
    except StudyError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
