"""The report of Dirac's and Güler's constraint analysis (thesis §1.9): rank, split,
constraints by generation, classes, integrability; printable and saved as JSON."""

import json
from collections.abc import Callable, Sequence
from pathlib import Path

import equinox as eqx
import numpy as np

from ..mechanics import GulerSystem, constraint_form_rank, guler_system, hessian_rank


class GenerationReport(eqx.Module):
    """One generation: its number (1 = primary), where it came from, the constraint indices,
    their classes and their values at the reference point."""

    generation: int
    origin: str
    indices: tuple[int, ...]
    classes: tuple[str, ...]
    values: tuple[float, ...]


class ConstraintReport(eqx.Module):
    """The analysis of a Lagrangian at a state, as plain Python data (host side).

    - `name`, `description`, `coordinates`;
    - `n`, `rank` of the Hessian (1.78), its `singular_values` and `null_space` (r vectors);
    - `regular`, `singular`: coordinate names of the split, `automatic_split`;
    - `generations`: `GenerationReport`s; `num_first_class`, `num_second_class`;
    - `fixed_times`, `free_times`: singular coordinates whose dt_μ/dt are fixed by the
      integrability conditions, and those left to the user (gauge);
    - `integrable`: the conditions closed (complete system);
    - `constraint_form_rank`: the rank of the one-forms W(q) where given, else `None`.
    """

    name: str
    description: str
    coordinates: tuple[str, ...]
    n: int
    rank: int
    singular_values: tuple[float, ...]
    null_space: tuple[tuple[float, ...], ...]
    regular: tuple[str, ...]
    singular: tuple[str, ...]
    automatic_split: bool
    generations: tuple[GenerationReport, ...]
    num_first_class: int
    num_second_class: int
    fixed_times: tuple[str, ...]
    free_times: tuple[str, ...]
    integrable: bool
    constraint_form_rank: int | None = None

    def to_dict(self) -> dict:
        """JSON-ready data (the content of `analysis.json`)."""
        d = {f: getattr(self, f) for f in self.__dataclass_fields__}
        d["generations"] = [{f: getattr(g, f) for f in g.__dataclass_fields__} for g in self.generations]
        return json.loads(json.dumps(d))

    @classmethod
    def from_dict(cls, data: dict) -> "ConstraintReport":
        """The report `to_dict` wrote; `ValueError` for missing fields."""
        try:
            gens = tuple(
                GenerationReport(
                    generation=int(g["generation"]),
                    origin=str(g["origin"]),
                    indices=tuple(int(i) for i in g["indices"]),
                    classes=tuple(g["classes"]),
                    values=tuple(float(v) for v in g["values"]),
                )
                for g in data["generations"]
            )
            fields = dict(data)
            fields["generations"] = gens
            for key in ("coordinates", "singular_values", "regular", "singular", "fixed_times", "free_times"):
                fields[key] = tuple(fields[key])
            fields["null_space"] = tuple(tuple(v) for v in fields["null_space"])
            return cls(**fields)
        except (KeyError, TypeError) as err:
            raise ValueError(f"not a constraint analysis report: {err}") from None

    def __str__(self) -> str:
        lines = [f"constraint analysis: {self.name}", f"  {self.description}"]
        lines.append(f"  coordinates: {', '.join(self.coordinates)}")
        lines.append(
            f"  Hessian (1.78): rank {self.rank} of {self.n}; singular values "
            + ", ".join(f"{s:.6g}" for s in self.singular_values)
        )
        for v in self.null_space:
            lines.append("  null vector: (" + ", ".join(f"{x:.6g}" for x in v) + ")")
        if self.constraint_form_rank is not None:
            lines.append(f"  constraint one-forms W(q): rank {self.constraint_form_rank}")
        split = "automatic" if self.automatic_split else "given"
        lines.append(
            f"  split ({split}): regular q_a = ({', '.join(self.regular)}), "
            f"singular q_mu = t_mu = ({', '.join(self.singular)})"
        )
        for g in self.generations:
            label = "primary" if g.generation == 1 else "secondary" if g.generation == 2 else "tertiary+"
            lines.append(f"  generation {g.generation} ({label}, {g.origin}): {len(g.indices)} constraints")
            for i, c, v in zip(g.indices, g.classes, g.values, strict=True):
                lines.append(f"    phi{i + 1}: {c} class, value {v:.3g} at the state")
        lines.append(f"  classes: {self.num_first_class} first class, {self.num_second_class} second class")
        if self.fixed_times:
            lines.append(f"  dt_mu fixed by the integrability conditions: {', '.join(self.fixed_times)}")
        if self.free_times:
            lines.append(f"  dt_mu free (gauge, user supplies t_mu(t)): {', '.join(self.free_times)}")
        lines.append(f"  integrable (complete system): {'yes' if self.integrable else 'no'}")
        return "\n".join(lines)


def report_from_system(
    system: GulerSystem,
    coordinates: Sequence[str],
    *,
    name: str = "",
    description: str = "",
    constraint_form_rank: int | None = None,
) -> ConstraintReport:
    """The `ConstraintReport` of an analysed `GulerSystem` with the coordinates' names."""
    names = tuple(coordinates)
    if len(names) != system.n:
        raise ValueError(f"{len(names)} coordinate names for {system.n} coordinates")
    classes = system.classes.classes
    gens = tuple(
        GenerationReport(
            generation=g.generation,
            origin=g.origin,
            indices=g.indices,
            classes=tuple(classes[i] for i in g.indices),
            values=tuple(float(v) for v in np.asarray(g.values)),
        )
        for g in system.generations
    )
    mu = system.split.singular
    nfirst = sum(1 for c in classes if c == "first")
    return ConstraintReport(
        name=name,
        description=description,
        coordinates=names,
        n=system.n,
        rank=system.hessian.rank,
        singular_values=tuple(float(s) for s in np.asarray(system.hessian.singular_values)),
        null_space=tuple(tuple(float(x) for x in v) for v in np.asarray(system.hessian.null_space).T),
        regular=tuple(names[i] for i in system.split.regular),
        singular=tuple(names[i] for i in mu),
        automatic_split=system.split.automatic,
        generations=gens,
        num_first_class=nfirst,
        num_second_class=len(classes) - nfirst,
        fixed_times=tuple(names[mu[j]] for j in system.fixed_times),
        free_times=tuple(names[mu[j]] for j in system.free_times),
        integrable=system.integrable,
        constraint_form_rank=constraint_form_rank,
    )


def analyze_constraints(
    L: Callable,
    q,
    qdot,
    coordinates: Sequence[str],
    *,
    singular: Sequence[int] | None = None,
    constraint_forms: Callable | None = None,
    name: str = "",
    description: str = "",
    **options,
) -> tuple[GulerSystem, ConstraintReport]:
    """Run `guler_system(L, q, qdot, singular=..., **options)` and report it; with
    `constraint_forms(q)` also the rank of the one-forms W(q). Raises as `guler_system`."""
    system = guler_system(L, q, qdot, singular=singular, **options)
    w_rank = None if constraint_forms is None else constraint_form_rank(constraint_forms, q)[0]
    report = report_from_system(
        system, coordinates, name=name, description=description, constraint_form_rank=w_rank
    )
    return system, report


class SingularSetReport(eqx.Module):
    """The rank report of a (regular) Lagrangian at points of its singular set, where no
    Güler analysis applies (the rank is not constant nearby): per point the Hessian rank
    and null vectors, and the rank of the constraint one-forms."""

    coordinates: tuple[str, ...]
    labels: tuple[str, ...]
    ranks: tuple[int, ...]
    null_spaces: tuple[tuple[tuple[float, ...], ...], ...]
    form_ranks: tuple[int | None, ...]

    def __str__(self) -> str:
        lines = [f"singular set ({', '.join(self.coordinates)}):"]
        for label, rank, ns, wr in zip(
            self.labels, self.ranks, self.null_spaces, self.form_ranks, strict=True
        ):
            form = "" if wr is None else f", constraint one-forms rank {wr}"
            lines.append(f"  {label}: Hessian rank {rank} of {len(self.coordinates)}{form}")
            for v in ns:
                lines.append("    null vector (" + ", ".join(f"{x:.6g}" for x in v) + ")")
        return "\n".join(lines)


def singular_set_report(
    L: Callable,
    states: Sequence[tuple],
    coordinates: Sequence[str],
    *,
    labels: Sequence[str] | None = None,
    constraint_forms: Callable | None = None,
    rtol: float = 1e-9,
) -> SingularSetReport:
    """Hessian rank (1.78) and null vectors of `L` at each `(q, qdot)` of `states`, and the
    rank of `constraint_forms(q)` if given (e.g. L₁ (2.8) at φ = ±60° and ±90°)."""
    ranks, nulls, forms = [], [], []
    for q, qdot in states:
        hr = hessian_rank(L, q, qdot, rtol=rtol)
        ranks.append(hr.rank)
        nulls.append(tuple(tuple(float(x) for x in v) for v in np.asarray(hr.null_space).T))
        forms.append(None if constraint_forms is None else constraint_form_rank(constraint_forms, q)[0])
    labels = tuple(labels) if labels is not None else tuple(f"state {i}" for i in range(len(states)))
    return SingularSetReport(
        coordinates=tuple(coordinates),
        labels=labels,
        ranks=tuple(ranks),
        null_spaces=tuple(nulls),
        form_ranks=tuple(forms),
    )


def save_report(report: ConstraintReport, path) -> Path:
    """Write `report.to_dict()` as JSON to `path` (a file, or a directory: `analysis.json`)."""
    path = Path(path)
    if path.is_dir():
        path = path / "analysis.json"
    path.write_text(json.dumps(report.to_dict(), indent=2))
    return path


def load_report(path) -> ConstraintReport:
    """The `ConstraintReport` saved by `save_report`."""
    path = Path(path)
    if path.is_dir():
        path = path / "analysis.json"
    return ConstraintReport.from_dict(json.loads(path.read_text()))
