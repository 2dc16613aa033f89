"""Re-measure the FEM tripod figures of docs/fem.md at the rest pose (u = 0).

    python benchmarks/measure_rest_pose.py condense [coarse|medium]   # Condensation
    python benchmarks/measure_rest_pose.py toppiece [coarse]          # top-piece rigidity
    python benchmarks/measure_rest_pose.py pushmass [coarse]          # Push / AddedMass
    python benchmarks/measure_rest_pose.py laws [coarse]              # Neo-Hookean vs co-rotational

Units: mm, s, rad (printed angles in deg), frequencies Hz, poles 1/s.
"""
import sys, time, math
import numpy as np
import scipy.sparse.linalg as spla
from softtripod.fem.tripod import Tripod, kabsch
from softtripod.simulation.fem_plant import FemPlantConfig, FemTripodPlant
from softtripod.simulation.disturbances import Push, AddedMass
from softtripod.fem.condensation import condense_details
from softtripod.fem.integrators import free_dofs
from softtripod.model.angles import U_MIN_RAD, U_MAX_RAD
np.set_printoptions(precision=3, suppress=True)
what = sys.argv[1]
level = sys.argv[2] if len(sys.argv) > 2 else "coarse"

if what == "toppiece":
    for factor in (10, 100, 1000, 10000):
        cfg = FemPlantConfig(mesh=level, top_piece_young_kPa=250.0 * factor)
        plant = FemTripodPlant(cfg)
        tr = plant.tripod
        plant.reset(np.zeros(3))
        P0 = plant.position.copy()
        ref = tr.rest_positions[tr.top_nodes]
        f0 = plant.integrator.stats.factorizations
        worst, swing = 0.0, []
        target = np.radians([15.0, 0.0, 0.0])
        for k in range(40):
            u = target * min(1.0, (k + 1) / 3.0)
            plant.step(u, 0.01)
            x = plant.snapshot()
            R, t = kabsch(ref, x[tr.top_nodes])
            worst = max(worst, np.abs(ref @ R.T + t - x[tr.top_nodes]).max())
            swing.append(plant.position.copy())
            if k == 2: P_ramp = plant.position.copy()
        swing = np.array(swing)
        Ps = tr.top_point(tr.static_pose(target))
        print(f"{factor}x: rigid dev max {worst:.4f} mm; P end ramp {P_ramp}; P at 0.4 s {swing[-1]}; static {Ps}; "
              f"P0 {P0}; Px swing {swing[:,0].min():.3f}..{swing[:,0].max():.3f}; refactorisations {plant.integrator.stats.factorizations - f0}")

elif what == "pushmass":
    plant = FemTripodPlant(FemPlantConfig(mesh=level)); P0 = plant.reset(np.zeros(3)).copy()
    print("P0", P0)
    plant = FemTripodPlant(FemPlantConfig(mesh=level), disturbances=[Push(0.0, 10.0, (0.0, -500.0, 0.0), leg=1, position=0.5)])
    plant.reset(np.zeros(3))
    for k in range(100): plant.step(np.zeros(3), 0.01)
    d = plant.position - P0
    print("push 0.5 N down mid-leg 1: dP", d, "towards leg1 (x)", d[0])
    plant = FemTripodPlant(FemPlantConfig(mesh=level), disturbances=[AddedMass(0.01, leg=2, position=0.5)])
    P = plant.reset(np.zeros(3))
    d = P - P0
    az = math.radians(120); toward = d[0]*math.cos(az) + d[2]*math.sin(az)
    print("10 g on leg 2: dP", d, "|dP|", np.linalg.norm(d), "towards leg 2", toward)

elif what == "laws":
    angles = [U_MIN_RAD, -0.25, 0.0, 0.25, 0.5, 0.75, 1.0, 1.25, U_MAX_RAD]
    for law in ("neo-hookean", "corotational"):
        tr = Tripod(level=level, law=law)
        out = []
        for a in angles:
            t0 = time.time()
            try:
                P = tr.top_point(tr.static_pose(np.full(3, a)))
                out.append((round(math.degrees(a), 2), round(P[1], 3), round(time.time()-t0, 1)))
            except Exception as exc:
                out.append((round(math.degrees(a), 2), type(exc).__name__))
        print(law, out)
    tr = Tripod(level=level)
    for u in ([U_MAX_RAD, U_MIN_RAD, U_MIN_RAD], [U_MIN_RAD, U_MAX_RAD, U_MAX_RAD]):
        for law in ("neo-hookean", "corotational"):
            try:
                print(law, np.degrees(u), Tripod(level=level, law=law).top_point(Tripod(level=level, law=law).static_pose(u)))
            except Exception as exc:
                print(law, np.degrees(u), type(exc).__name__, exc)

elif what == "condense":
    tr = Tripod(level=level)
    d = condense_details(tr)
    print("P0", d.P0)
    print("S mm/rad\n", d.static_gain)
    print("guyan Hz", d.natural_frequencies_hz())
    model = tr.build_model()
    free = free_dofs(model.n_nodes, tr.fixed_nodes)
    K = model.tangent_stiffness(d.x0).tocsr()[free][:, free].tocsc()
    M = model.mass_matrix().tocsr()[free][:, free].tocsc()
    lam = np.sort(spla.eigsh(K, k=3, M=M, sigma=0, which="LM", return_eigenvectors=False))
    print("fem Hz", np.sqrt(lam) / (2*np.pi))
    A = np.block([[np.zeros((3,3)), np.eye(3)], [d.model.A_p, d.model.A_v]])
    print("poles", np.sort_complex(np.linalg.eigvals(A)))
    # finite-difference check of the static gain
    h = 2e-3
    J = np.zeros((3,3))
    for i in range(3):
        e = np.zeros(3); e[i] = h
        J[:, i] = (tr.top_point(tr.static_pose(e)) - tr.top_point(tr.static_pose(-e))) / (2*h)
    print("fd rel err", np.abs(J - d.static_gain).max() / np.abs(d.static_gain).max())
