"""couplet.run: the run layer. Case files, their validation, the launcher, sweeps and the in-process twin.

The only code that knows the list of solvers: it maps `solver = "fdm"` to the program
`couplet.solvers.fdm` and checks each domain's parameters against that solver's `config.Params`.
Dependencies go one way: couplet.run -> couplet.solvers -> couplet.interface.
"""
