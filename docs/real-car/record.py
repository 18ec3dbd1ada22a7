# A body-accelerometer recording: time, speed (or odometer), body acceleration + noise + bias.
import sys, csv, random
sim, drive, out, sigma, bias, column = sys.argv[1], sys.argv[2], sys.argv[3], float(sys.argv[4]), float(sys.argv[5]), sys.argv[6]
random.seed(11)
s = list(csv.DictReader(open(sim))); d = list(csv.DictReader(open(drive)))
with open(out, 'w') as f:
    f.write(f'time_s,{column},body_acc_mps2\n')
    for a, b in zip(s, d):
        f.write(f"{a['time_s']},{b[column]},{float(a['body_acc_mps2']) + bias + random.gauss(0, sigma):.12e}\n")
