"""
A sweep on a Dask cluster
=========================

:func:`zerodyn.studies.sweep.sweep` sends its cases to an existing Dask scheduler
when given its address (``scheduler="tcp://host:port"``; ``zerodyn sweep
--scheduler ADDRESS`` on the command line). The workers must be able to import
zerodyn and should share a warm model cache (``ZERODYN_CACHE_DIR``); results come
back to the calling process, which alone writes files, so the workers need no shared
file system.

On a real cluster the scheduler and workers are started separately, e.g.::

    dask scheduler                          # on one host, prints tcp://HOST:8786
    dask worker tcp://HOST:8786 --nthreads 1 --nworkers 4   # on each worker host
    zerodyn sweep --vary EI2=20:80:25 --vary m2=0.5:2.5:9 --scheduler tcp://HOST:8786

This example starts a small cluster of two worker processes on this machine's
loopback interface, runs a tiny sweep on it and shuts it down.
"""

# %%
# A local cluster
# ---------------
# One thread per worker: the parallelism is across cases. Four cases of the
# zero-dynamics study on a coarse grid, no simulation. Worker processes import this
# script again when they start, so the code that starts the cluster sits under the
# usual ``__main__`` guard.
from distributed import Client, LocalCluster

from zerodyn.studies.sweep import run_sweep
from zerodyn.params import Params

if __name__ == "__main__":
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      host="127.0.0.1", dashboard_address=None,
                      worker_dashboard_address=None) as cluster, Client(cluster) as client:
        print("scheduler:", cluster.scheduler_address, "| workers:",
              len(client.scheduler_info()["workers"]))
        result = run_sweep(Params(), {"Im2": [5e-5, 1e-4], "N2": [50.0, 75.0]},
                           scheduler=cluster.scheduler_address, points=21,
                           simulate=False)

# %%
# The result
# ----------
# The same table a local run gives; the ``worker`` column says which process
# computed each case. With ``out=DIR`` every finished case is also written to
# ``DIR/cases/`` as it arrives, so an interrupted sweep resumes where it stopped.
if __name__ == "__main__":
    print(result.backend, f"| {result.n_ok} ok in {result.wall_time:.1f} s")
    print(result.table[["Im2", "N2", "pole_frequency_phi1_rad_s", "pole_frequency_phi2_rad_s",
                        "verdict", "worker"]].to_string(index=False))

# %%
# What the cases say
# ------------------
# The motor data enter the zero dynamics only through :math:`(N_2 - 1) I_{m2}`,
# which lowers the inertia of the link-1 mode (:doc:`/theory/closed_form`): the
# link-1 mode (φ1) follows the closed form, the link-2 mode (φ2) does not move.
if __name__ == "__main__":
    import matplotlib.pyplot as plt
    import numpy as np

    from zerodyn.analysis.closed_form import zero_dynamics_frequencies

    table = result.table
    rotor = (table["N2"] - 1.0) * table["Im2"]
    curve = np.linspace(2e-3, 1.2e-2, 100)
    base = Params()
    closed = np.array([zero_dynamics_frequencies(base.replace(Im2=v / (base.N2 - 1.0)))
                       for v in curve])
    fig, ax = plt.subplots(figsize=(7, 4), layout="constrained")
    ax.plot(curve * 1e3, closed, "k-", lw=0.8)
    ax.plot([], [], "k-", lw=0.8, label="closed form at rest")
    ax.plot(rotor * 1e3, table["pole_frequency_phi1_rad_s"], "o",
            label="cases, link-1 mode (φ1)")
    ax.plot(rotor * 1e3, table["pole_frequency_phi2_rad_s"], "s",
            label="cases, link-2 mode (φ2)")
    ax.set_xlabel("(N2 − 1) Im2 [10⁻³ kg m²]")
    ax.set_ylabel("pole frequency at t = 0 [rad/s]")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    plt.show()
