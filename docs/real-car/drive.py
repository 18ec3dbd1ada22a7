# Makes a varying-speed drive over a profile: the road as heights on a time grid (a "profile"
# whose distance axis is time at 1 m/s, so `simulate --speed-mps 1 --rate-hz 512` samples it
# exactly), and the drive's speed and odometer, for the recording.
import sys, math, csv
profile, out_road, out_drive, seconds, v0, dv, period, start = sys.argv[1], sys.argv[2], sys.argv[3], float(sys.argv[4]), float(sys.argv[5]), float(sys.argv[6]), float(sys.argv[7]), float(sys.argv[8])
xs, zs = [], []
with open(profile) as f:
    first = f.readline()
    names = first.strip().split(',')
    if 'distance_m' in names:
        ix, iz = names.index('distance_m'), names.index('elevation_m')
    else:
        ix, iz = 0, 1
        f.seek(0)
    for line in f:
        parts = line.replace(',', ' ').split()
        try:
            x, z = float(parts[ix]), float(parts[iz])
        except (ValueError, IndexError):
            continue
        xs.append(x); zs.append(z)
def at(d):
    lo, hi = 0, len(xs) - 1
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if xs[mid] <= d: lo = mid
        else: hi = mid
    t = (d - xs[lo]) / (xs[hi] - xs[lo])
    return zs[lo] + t * (zs[hi] - zs[lo])
rate = 512.0
n = int(seconds * rate) + 1
d = start
with open(out_road, 'w') as r, open(out_drive, 'w') as w:
    r.write('distance_m,elevation_m\n'); w.write('time_s,speed_mps,distance_m\n')
    for k in range(n):
        t = k / rate
        v = v0 + dv * math.sin(2 * math.pi * t / period)
        if k > 0:
            tp = (k - 1) / rate
            vp = v0 + dv * math.sin(2 * math.pi * tp / period)
            d += 0.5 * (v + vp) / rate
        r.write(f'{t:.9f},{at(d):.12e}\n'); w.write(f'{t:.9f},{v:.9f},{d:.9f}\n')
