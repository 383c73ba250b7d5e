"""The workflow's door onto a stage, without Snakemake: a rule's script run with the `snakemake` object it reads
(config, params, input, output, wildcards, log), so that a test can put it beside the command line's door."""

import runpy
import types
from pathlib import Path

SCRIPTS = Path(__file__).resolve().parents[1] / "scripts"


class _Files(types.SimpleNamespace):
    def keys(self):
        return vars(self).keys()


def run_script(name: str, *, config: dict, log, input: dict, output: dict, params: dict | None = None,
               wildcards: dict | None = None) -> None:
    """scripts/NAME.py run as its rule would run it."""
    snakemake = types.SimpleNamespace(config=config, log=[str(log)], params=types.SimpleNamespace(**(params or {})),
                                      input=_Files(**{k: str(v) for k, v in input.items()}),
                                      output=_Files(**{k: str(v) for k, v in output.items()}),
                                      wildcards=types.SimpleNamespace(**(wildcards or {})))
    runpy.run_path(str(SCRIPTS / f"{name}.py"), init_globals={"snakemake": snakemake})
