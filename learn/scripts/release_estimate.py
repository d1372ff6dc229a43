# Release-state estimators against the demonstration simulator's ground truth.
#   python3 learn/scripts/release_estimate.py DATASET_DIR TRUTH.json
# DATASET_DIR from `ballista demos preprocess`, TRUTH.json from `ballista demos simulate --truth`.
# For each estimator: the implied landing (ballistic, g = 9.81, to the target's ground plane) from
# the effector at the first sample with release >= 0.5, against the landing of the simulator's
# true release state (same ballistic model). "scatter" is the mean distance after removing the
# mean offset; "LOO floor" the leave-one-out miss of a linear least-squares predictor of the
# implied landing from the target (what a policy conditioned on the target cannot beat).
import csv, json, math, sys
import numpy as np

ds, truth_path = sys.argv[1], sys.argv[2]
dataset, truth = json.load(open(ds + '/dataset.json')), json.load(open(truth_path))

def landing(p, v, ground_z):
    a, b, c = -4.905, v[2], p[2] - ground_z
    t = (-b - math.sqrt(b * b - 4 * a * c)) / (2 * a)
    return np.array([p[0] + v[0] * t, p[1] + v[1] * t])

def central_difference(P, i, h=2):
    a, b = max(0, i - h), min(len(P) - 1, i + h)
    return P[i], (P[b] - P[a]) * 100 / (b - a)

def quadratic_fit(P, i, h=6):
    ks = np.arange(max(0, i - h), min(len(P), i + h + 1))
    c = np.polyfit((ks - i) / 100.0, P[ks], 2)
    return c[2], c[1]

estimators = {'central difference ±2': central_difference, 'quadratic fit ±6': quadratic_fit}
implied = {n: [] for n in estimators}
true_landing, targets = [], []
for d, t in zip(dataset['demos'], truth):
    rows = list(csv.DictReader(open(ds + '/' + d['file'])))
    P = np.array([[float(r[c]) for c in 'xyz'] for r in rows])
    i = next(k for k, r in enumerate(rows) if float(r['release']) >= 0.5)
    target = np.array([float(rows[0]['target_' + c]) for c in 'xyz'])
    origin = np.array(d['origin_m'])
    true_landing.append(landing(np.array(t['release_position_m']) - origin,
                                np.array(t['release_velocity_m_s']), target[2]))
    targets.append(target)
    for n, f in estimators.items():
        implied[n].append(landing(*f(P, i), target[2]))
true_landing, X = np.array(true_landing), np.c_[np.array(targets), np.ones(len(targets))]

def loo(Y):
    out = []
    for k in range(len(Y)):
        m = np.arange(len(Y)) != k
        c = np.linalg.lstsq(X[m], Y[m], rcond=None)[0]
        out.append(np.linalg.norm(X[k] @ c - Y[k]))
    return np.mean(out)

print(f'true release: LOO floor {loo(true_landing):.4f} m')
for n, L in implied.items():
    L = np.array(L)
    offset = (L - true_landing).mean(0)
    scatter = np.linalg.norm(L - true_landing - offset, axis=1).mean()
    print(f'{n}: offset x {offset[0]:+.3f} m, scatter {scatter:.4f} m, LOO floor {loo(L):.4f} m')
