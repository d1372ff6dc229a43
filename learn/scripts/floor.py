# Floors for a policy conditioned on the target: least-squares linear predictors fitted on the
# policy's training demonstrations, scored on its validation demonstrations. The implied landing
# uses the evaluation's release state: a quadratic fitted over ±6 samples around the release.
import csv, json, math, sys
import numpy as np
ds, model = sys.argv[1], sys.argv[2]
val = set(json.load(open(model + '/policy.json'))['training']['validation_demos'])
X, L, R, V = [], [], [], []
for d in json.load(open(ds + '/dataset.json'))['demos']:
    r = list(csv.DictReader(open(ds + '/' + d['file'])))
    i = next(k for k, x in enumerate(r) if float(x['release']) >= 0.5)
    ks = np.arange(max(0, i - 6), min(len(r), i + 7))
    c = np.polyfit((ks - i) / 100.0, np.array([[float(r[k][a]) for a in 'xyz'] for k in ks]), 2)
    p, v = c[2], c[1]
    A, B, C = -4.905, v[2], p[2] - float(r[0]['target_z'])
    t = (-B - math.sqrt(B * B - 4 * A * C)) / (2 * A)
    X.append([1] + [float(r[0]['target_' + a]) for a in 'xyz'])
    L.append([p[0] + v[0] * t, p[1] + v[1] * t]); R.append(i); V.append(d['name'] in val)
X, L, R, V = np.array(X), np.array(L), np.array(R, float), np.array(V)
fit = lambda y: np.linalg.lstsq(X[~V], y[~V], rcond=None)[0]
land = np.linalg.norm(X[V] @ fit(L) - L[V], axis=1)
rel = np.abs(X[V] @ fit(R) - R[V])
print(f"{model}: landing floor {land.mean():.4f} m {np.round(land, 3)}; release-sample floor {rel.mean():.2f} {np.round(rel, 1)}")
loo = lambda y: np.mean([np.linalg.norm(np.atleast_1d(X[k] @ np.linalg.lstsq(np.delete(X, k, 0), np.delete(y, k, 0), rcond=None)[0] - y[k])) for k in range(len(X))])
print(f"leave-one-out over all {len(X)}: landing {loo(L):.4f} m; release sample {loo(R):.2f}")
