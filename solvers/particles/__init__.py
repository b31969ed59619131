"""The particle engine every particle solver (DPD, MD, SPH) is built on.

- `cells`: cell grids over a rank's brick, the half-stencil table with periodic shifts, the sort by cell.
- `pairs`: `make_pair_loop(pair_fn)`, the generic half-stencil pair loop around any inlined pair force
  (per-type parameters are tables the pair function reads), with a numpy brute-force reference.
- `verlet`: Verlet lists around the same pair functions (`make_list_loop`), across ranks: ghosts kept
  between builds and refreshed along their recorded routes.
- `forces`: pair-force pieces two solvers share (LJ 12-6; the DPD dissipative and random force).
- `rng`: counter-based pair random numbers keyed by (seed, step, min id, max id).
- `decomposition`: the brick of each rank, its neighbours, periodic and Lees-Edwards images, Newton
  mode (one-sided ghosts), collectives; with `ghosts` (migration, ghost layers, ghost values and
  sums, ghost plans: refresh and return along recorded routes), `messages` (neighbour messages
  with timeouts) and `packing` (numba pack/unpack kernels): the engine's only MPI modules.
- `state`, `system`: particle arrays and the per-step refresh (migrate, ghosts, sort).
- `integrate`: velocity-Verlet kicks and drifts (DPD's and MD's); `walls`: frozen layers, reflection, adaptive wall force.
- `fluctuations`: Fourier modes of density and momentum (complex, L/T split), time correlations over all
  origins with block errors, equal-time variances, fits of nu and (c_T, Gamma_T); `shear_fluctuations`: the
  same under Lees-Edwards (advected admissible k(t)); `hydrodynamics`: the theory ACFs; `fluctuation_report`:
  analysis of a run's modes to metrics, HDF5 and PNG.
- `analysis`: block averages, g(r), binned profiles (HDF5/XDMF output and checkpoints: `couplet.solvers.common.output`).
"""
