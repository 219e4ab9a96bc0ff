"""Error types that carry what a user needs to fix the problem (docs/outputs.md, "Exit status").

    try:
        scenario = load_scenario("scenarios/paper.yaml")
    except ScenarioError as err:
        print(err)          # "scenarios/paper.yaml: cars[1].start: inside the left wall margin"
        sys.exit(2)

`ScenarioError` is bad input (exit 2). `DivergenceError` is a run whose state left the domain
of L; backends catch it, save what they have and report it (exit 1).
"""

from __future__ import annotations

# Exit status of every command (docs/outputs.md): passed, a check failed, bad input, signals.
EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2
EXIT_SIGNAL = {"SIGINT": 130, "SIGTERM": 143}


class ScenarioError(ValueError):
    """Bad input: the file, the key path inside it and what was expected."""

    def __init__(self, source: str, key_path: str, message: str) -> None:
        self.source = source
        self.key_path = key_path
        self.message = message
        where = f"{source}: {key_path}: " if key_path else f"{source}: "
        super().__init__(one_line(where + message))


def one_line(text: str, limit: int = 2000) -> str:
    """`text` as one printable line: control characters escaped, at most `limit` characters."""
    if not text.isprintable():
        text = "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)
    return text if len(text) <= limit else text[:limit - 3] + "..."


class DivergenceError(RuntimeError):
    """The state left the domain of L (or became non-finite) at time `t`; `term` names why."""

    def __init__(self, t: float, term: str) -> None:
        self.t = t
        self.term = term
        super().__init__(f"stopped at t = {t:.4f}: {term}")


class IntegratorError(DivergenceError):
    """The error-controlled integrator could not take a step above its floor at time `t`
    (its error estimate would not shrink): a failure of the numerics, not of the controller.
    Its stop reason starts with "integrator:" and studies count it as `integrator_failure`."""

    def __init__(self, t: float, step: float) -> None:
        self.step = step
        super().__init__(t, f"integrator: step size underflow at t = {t:.6g} "
                            f"(step {step:.3g} s below the floor)")
