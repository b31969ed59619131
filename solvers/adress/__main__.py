"""python -m couplet.solvers.adress RUN/case.json --domain DOMAIN [--out RUN] (normally started by `couplet run`)."""
from couplet.solvers.common.driver import main

from .config import Params
from .solver import run

if __name__ == "__main__":
    main(run, Params)
