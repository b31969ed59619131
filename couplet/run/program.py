"""The third-party program contract: write a domain of a couplet case in a few lines.

A program is started by the launcher as `python PROGRAM RUN/case.json --domain D --out RUN`.
`couplet.run.program.main(run, Params)` does everything around the physics, exactly as for
couplet's own solvers (it is their driver, couplet.solvers.common.driver):

- parses those arguments and reads the domain's part of the resolved case;
- validates the domain's `params` table against the program's `Params` dataclass (unknown keys
  with did-you-mean, types, `__post_init__` range checks raising ValueError("key: msg") through
  `couplet.run.program.require`); the launcher has already checked them at `couplet check`;
- joins the domain's communicator and opens its interfaces with the case's `run.timeout` and each
  interface's `dim` (two programs that open one interface with different dims fail at open);
- calls `run(ctx)`; `ctx.progress(t, steps)` feeds the launcher's progress line, `ctx.unifaces`,
  `ctx.fields(name)` (the samplers of case.toml), `ctx.params`, `ctx.run` and `ctx.out` are there;
- writes RUN/D/result.json with the metrics `run` returns, start-up and coupling time;
- makes any failure end the whole job with the domain named: an uncaught exception, and a
  `sys.exit(code)` with a non-zero code.

How the launcher learns a script's Params: `couplet check` reads the script's source (it does not
run it) and, when it defines a top-level `class Params`, imports it as a module (not as
`__main__`, so the program does not start) and validates the case's table against it. A script
that defines Params must therefore start itself under `if __name__ == "__main__":`; one without
a Params class is never imported and gets its table as plain data (raw couplet.interface
programs keep working). A program given as a module (`solver = "mypkg.prog"`) declares its
dataclass as `mypkg.prog.config.Params`, as couplet's solvers do.
"""
from __future__ import annotations

from couplet.solvers.common.driver import Context, main
from couplet.solvers.common.params import require

__all__ = ["Context", "main", "require"]
