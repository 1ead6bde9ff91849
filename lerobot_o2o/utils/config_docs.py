"""The config reference (``docs/configs.md``), generated from the config dataclasses themselves.

Every field's type and default come from the dataclass, its description from the comment in the source:
the comment lines directly above the field and any comment after it on its own line(s). Section dividers
(``# -- networks ----``) are skipped. Regenerate the page with::

    .venv/bin/python -m lerobot_o2o.utils.config_docs > docs/configs.md

``tests/test_docs.py`` fails when the page and the code disagree.
"""

from __future__ import annotations

import ast
import dataclasses
import enum
import importlib
import inspect
import io
import json
import re
import textwrap
import tokenize
from dataclasses import dataclass
from typing import Any

REGENERATE = ".venv/bin/python -m lerobot_o2o.utils.config_docs > docs/configs.md"
_DIVIDER = re.compile(r"^--.*-+$")


@dataclass(frozen=True)
class Section:
    """One table of the reference: the fields a class declares (and those of ``bases``)."""

    level: int  # markdown heading level
    title: str  # heading text (the CLI prefix)
    target: str  # "module:Class"
    about: str = ""  # a sentence under the heading
    bases: tuple[str, ...] = ()  # "module:Class" of base classes whose fields are listed too, first


SECTIONS = (
    Section(
        2,
        "`lerobot-o2o-train`",
        "lerobot_o2o.rl.config:TrainConfig",
        "The offline → online trainer (`lerobot_o2o/rl/trainer.py`, its config in `rl/config.py`); also what `--config_path=configs/recipes/*.json` "
        "holds and what a run writes to `train_config.json`.",
    ),
    Section(3, "`--dataset.*`", "lerobot_o2o.rl.config:DatasetConfig", "The demos the run starts from."),
    Section(3, "`--eval.*`", "lerobot_o2o.rl.config:EvalConfig", "The evaluations written to `eval.csv`."),
    Section(
        3,
        "`--policy.*` with `--policy.type=o2o_td3`",
        "lerobot_o2o.policies.o2o_td3.configuration_o2o_td3:O2OTD3Config",
        "O2O-TD3, the paper's method (the default policy). The fields both policies share come first (they "
        "are `FeaturePolicyConfig`'s: the observation and the TD target), then O2O-TD3's own.",
        bases=("lerobot_o2o.policies.feature_config:FeaturePolicyConfig",),
    ),
    Section(
        4,
        "`--policy.trials.*`",
        "lerobot_o2o.policies.o2o_td3.configuration_o2o_td3:O2OTrials",
        "Experimental switches of `o2o_td3`, kept for the experiments that measured them "
        "(`docs/experiments.md`); the defaults are the method.",
    ),
    Section(
        3,
        "`--policy.*` with `--policy.type=ferm_sac`",
        "lerobot_o2o.policies.ferm_sac.configuration_ferm_sac:FermSACConfig",
        "The FERM baseline's SAC. It also takes every observation field of the `o2o_td3` table "
        "(`FeaturePolicyConfig`: `encoder_path`, `finetune_encoder`, `discount`, `n_step`, ...), except "
        "`privileged_critic`.",
    ),
    Section(
        3,
        "`--policy.*` with `--policy.type=o2o_td3_rl`",
        "lerobot_o2o.lerobot_rl.configuration_o2o_td3_rl:O2OTD3RLConfig",
        "O2O-TD3 under LeRobot's actor–learner (`python -m lerobot.rl.learner`, "
        "`docs/actor-learner.md`): every `o2o_td3` field, and these that LeRobot's learner and actor read.",
    ),
    Section(
        4,
        "`--policy.actor_learner_config.*`",
        "lerobot_o2o.lerobot_rl.configuration_o2o_td3_rl:ActorLearnerConfig",
        "The learner's address and its weight pushes.",
    ),
    Section(
        4,
        "`--policy.concurrency.*`",
        "lerobot_o2o.lerobot_rl.configuration_o2o_td3_rl:ConcurrencyConfig",
        "Threads or processes for the transport.",
    ),
    Section(
        2,
        "`lerobot-o2o-pretrain`",
        "lerobot_o2o.scripts.pretrain:PretrainConfig",
        "CURL pretraining (`lerobot_o2o/scripts/pretrain.py`).",
    ),
    Section(
        3, "`--dataset.*`", "lerobot_o2o.scripts.pretrain:DatasetInputConfig", "The frames to pretrain on."
    ),
    Section(
        3,
        "`--curl.*`",
        "lerobot_o2o.encoders.config:CurlConfig",
        "The encoder and its pretraining; saved as the encoder's `config.json`.",
    ),
    Section(
        2,
        "`lerobot-o2o-record`",
        "lerobot_o2o.scripts.record:RecordConfig",
        "Recording scripted-expert episodes into a LeRobot dataset (`lerobot_o2o/scripts/record.py`).",
    ),
    Section(3, "`--dataset.*`", "lerobot_o2o.scripts.record:DatasetOutputConfig", "Where the dataset goes."),
    Section(
        2,
        "`--env.type=o2o_fetch`",
        "lerobot_o2o.envs.configs:O2OFetchEnvConfig",
        "The LeRobot env config (`lerobot-eval`, `lerobot-train`); the fields it declares itself (LeRobot's "
        "`EnvConfig` has the rest).",
    ),
)

HEADER = f"""# Config reference

Every field of the project's configs, with its type, its default and the comment it carries in the
source. Each is a command-line flag (nested configs with dots: `--dataset.root=...`,
`--policy.alpha=1.0`) and a key of the JSON file given to `--config_path`. Where a default differs from
the paper, the comment says why; [method](method.md) gathers these deviations in one table.

This page is generated from the code: regenerate it with `{REGENERATE}`."""


def _load(target: str) -> type:
    module, name = target.split(":")
    return getattr(importlib.import_module(module), name)


def _comments(source: str) -> tuple[dict[int, str], set[int]]:
    """Comment text per line of ``source`` and the lines that hold nothing but a comment."""
    comments: dict[int, str] = {}
    code_lines: set[int] = set()
    for tok in tokenize.generate_tokens(io.StringIO(source).readline):
        if tok.type == tokenize.COMMENT:
            comments[tok.start[0]] = tok.string.lstrip("#").strip()
        elif tok.type not in (
            tokenize.NL,
            tokenize.NEWLINE,
            tokenize.INDENT,
            tokenize.DEDENT,
            tokenize.ENDMARKER,
        ):
            code_lines.update(range(tok.start[0], tok.end[0] + 1))
    return comments, {line for line in comments if line not in code_lines}


@dataclass(frozen=True)
class _Field:
    name: str
    annotation: str
    default_source: str | None  # the default's expression as written
    comment: str


def _declared_fields(cls: type) -> list[_Field]:
    """The fields ``cls``'s own body declares, in order, with their source comments."""
    source = textwrap.dedent(inspect.getsource(cls))
    comments, comment_only = _comments(source)
    tree = ast.parse(source)
    node = next(n for n in tree.body if isinstance(n, ast.ClassDef) and n.name == cls.__name__)
    names = {f.name for f in dataclasses.fields(cls)}
    out = []
    for stmt in node.body:
        if not (isinstance(stmt, ast.AnnAssign) and isinstance(stmt.target, ast.Name)):
            continue
        if stmt.target.id not in names:  # a ClassVar, not a field
            continue
        above = []
        line = stmt.lineno - 1
        while line in comment_only:
            above.append(comments[line])
            line -= 1
        above = [c for c in reversed(above) if not _DIVIDER.match(c)]
        inline = [comments[n] for n in range(stmt.lineno, stmt.end_lineno + 1) if n in comments]
        default = ast.unparse(stmt.value) if stmt.value is not None else None
        out.append(_Field(stmt.target.id, ast.unparse(stmt.annotation), default, " ".join(above + inline)))
    return out


class _Unrenderable(Exception):
    pass


def _value(value: Any) -> str:
    """A default as it is written in a JSON config (``null``, ``true``, lists for tuples)."""
    if isinstance(value, enum.Enum):
        return _value(value.value)
    if value is None or isinstance(value, bool | str):
        return json.dumps(value)
    if isinstance(value, int | float):
        return repr(value)
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_value(v) for v in value) + "]"
    if isinstance(value, dict) and all(isinstance(k, str) for k in value):
        return "{" + ", ".join(f"{json.dumps(k)}: {_value(v)}" for k, v in value.items()) + "}"
    raise _Unrenderable


def _default(cls: type, f: _Field) -> str:
    spec = next(x for x in dataclasses.fields(cls) if x.name == f.name)
    if spec.default is not dataclasses.MISSING:
        value = spec.default
    elif spec.default_factory is not dataclasses.MISSING:
        factory = spec.default_factory
        if inspect.isclass(factory) and dataclasses.is_dataclass(factory):
            return f"{factory.__name__}()"
        value = factory()
    else:
        return "(required)"
    try:
        return _value(value)
    except _Unrenderable:
        source = f.default_source or ""
        match = re.fullmatch(r"field\(default_factory=lambda: (.*)\)", source, re.S)
        return match.group(1) if match else source


def _cell(text: str, code: bool = False) -> str:
    text = text.replace("|", "\\|")
    if code:
        return f"`{text}`"
    return text.replace("<", "&lt;")


def _about(cls: type, f: _Field) -> str:
    """The field's comment; for a nested config without one, where its fields are."""
    if f.comment:
        return f.comment
    factory = next(x for x in dataclasses.fields(cls) if x.name == f.name).default_factory
    if inspect.isclass(factory) and dataclasses.is_dataclass(factory):
        return f"the `--{f.name}.*` fields: `{factory.__name__}`, below"
    return ""


def _table(rows: list[tuple[type, _Field]]) -> str:
    lines = ["| field | type | default | what it is |", "|---|---|---|---|"]
    for cls, f in rows:
        cells = [
            _cell(f.name, True),
            _cell(f.annotation, True),
            _cell(_default(cls, f), True),
            _cell(_about(cls, f)),
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _section(section: Section) -> str:
    cls = _load(section.target)
    parts = [f"{'#' * section.level} {section.title} ({cls.__name__})"]
    if section.about:
        parts.append(section.about)
    rows: list[tuple[type, _Field]] = []
    for base in section.bases:
        rows += [(cls, f) for f in _declared_fields(_load(base))]
    own = [(cls, f) for f in _declared_fields(cls)]
    overridden = {f.name for _, f in own}
    rows = [r for r in rows if r[1].name not in overridden] + own
    listed = {f.name for _, f in rows}
    parts.append(_table(rows))
    if section.bases:
        inherited = [f.name for f in dataclasses.fields(cls) if f.name not in listed]
        if inherited:
            names = ", ".join(f"`{n}`" for n in inherited)
            parts.append(f"LeRobot's own `PreTrainedConfig` fields, documented by LeRobot: {names}.")
    return "\n\n".join(parts)


def config_reference() -> str:
    """The whole reference page (markdown; ``print`` adds the file's final newline)."""
    return "\n\n".join([HEADER, *(_section(s) for s in SECTIONS)])


if __name__ == "__main__":
    print(config_reference())
