"""Score a field, or a 3DGS export of it, against a capture's held-out photographs, outside
plf-eval: the method of data/mitsuba-teapot/README.md. Per held-out view, the points that the view
truly sees (truth_test.npz, by ray casting against the true surface), each point's colour
against the nearest pixel of its projection, display values clamped to [0, 1]; PSNR per view,
then the mean over views (and the pooled PSNR beside it).

  cargo run --release -p plf-eval --example reconstruct_views -- F.plf DATASET/transforms_test.json F.f32
  python3 tools/independent_score.py DATASET --colours F.f32
  plf-eval export F.plf --format 3dgs -o F.ply
  python3 tools/independent_score.py DATASET --gaussians F.ply

Needs numpy and pillow (pip install numpy pillow).
"""
import argparse
import json
import math

import numpy as np
from PIL import Image

# Real SH constants of the Gaussian-splatting reference implementation (degree <= 3).
C0 = 0.28209479177387814
C1 = 0.4886025119029199
C2 = [1.0925484305920792, -1.0925484305920792, 0.31539156525252005, -1.0925484305920792,
      0.5462742152960396]
C3 = [-0.5900435899266435, 2.890611442640554, -0.4570457994644658, 0.3731763325901154,
      -0.4570457994644658, 1.445305721320277, -0.5900435899266435]


def read_binary_ply(path):
    data = open(path, 'rb').read()
    end = data.index(b'end_header\n') + len(b'end_header\n')
    header = data[:end].decode()
    count = int([l for l in header.split('\n') if l.startswith('element vertex')][0].split()[2])
    props = [l.split()[2] for l in header.split('\n') if l.startswith('property float')]
    values = np.frombuffer(data[end:], dtype='<f4', count=count * len(props))
    return {p: values.reshape(count, len(props))[:, i] for i, p in enumerate(props)}


def gaussian_colours(ply, points, eye):
    """The 3DGS colour of every Gaussian seen from `eye` (direction camera to point)."""
    dc = np.stack([ply['f_dc_%d' % i] for i in range(3)], 1)
    rest = np.stack([ply['f_rest_%d' % i] for i in range(45)], 1).reshape(-1, 3, 15)
    d = points - eye
    d /= np.linalg.norm(d, axis=1)[:, None]
    x, y, z = d[:, 0:1], d[:, 1:2], d[:, 2:3]
    xx, yy, zz, xy, yz, xz = x * x, y * y, z * z, x * y, y * z, x * z
    r = C0 * dc - C1 * y * rest[:, :, 0] + C1 * z * rest[:, :, 1] - C1 * x * rest[:, :, 2]
    r += (C2[0] * xy * rest[:, :, 3] + C2[1] * yz * rest[:, :, 4]
          + C2[2] * (2 * zz - xx - yy) * rest[:, :, 5] + C2[3] * xz * rest[:, :, 6]
          + C2[4] * (xx - yy) * rest[:, :, 7])
    r += (C3[0] * y * (3 * xx - yy) * rest[:, :, 8] + C3[1] * xy * z * rest[:, :, 9]
          + C3[2] * y * (4 * zz - xx - yy) * rest[:, :, 10]
          + C3[3] * z * (2 * zz - 3 * xx - 3 * yy) * rest[:, :, 11]
          + C3[4] * x * (4 * zz - xx - yy) * rest[:, :, 12] + C3[5] * z * (xx - yy) * rest[:, :, 13]
          + C3[6] * x * (xx - 3 * yy) * rest[:, :, 14])
    return np.maximum(r + 0.5, 0.0)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('dataset')
    ap.add_argument('--colours', help='reconstructions from the reconstruct_views example')
    ap.add_argument('--gaussians', help='a 3DGS PLY from plf-eval export')
    ap.add_argument('--split', default='test')
    a = ap.parse_args()
    ply = read_binary_ply(a.dataset + '/points.ply')
    points = np.stack([ply['x'], ply['y'], ply['z']], 1).astype(np.float64)
    t = json.load(open('%s/transforms_%s.json' % (a.dataset, a.split)))
    vis = np.load('%s/truth_%s.npz' % (a.dataset, a.split))
    if a.colours:
        rec = np.fromfile(a.colours, dtype='<f4').reshape(len(t['frames']), len(points), 3)
    gs = read_binary_ply(a.gaussians) if a.gaussians else None
    gs_points = np.stack([gs['x'], gs['y'], gs['z']], 1).astype(np.float64) if gs else None
    per_view, se, count = [], 0.0, 0
    for i, frame in enumerate(t['frames']):
        name = frame['file_path'] if frame['file_path'].endswith('.png') else frame['file_path'] + '.png'
        img = np.asarray(Image.open('%s/%s' % (a.dataset, name)).convert('RGBA')).astype(np.float64) / 255
        h, w = img.shape[:2]
        focal = 0.5 * w / math.tan(0.5 * t['camera_angle_x'])
        m = np.array(frame['transform_matrix'])
        eye = m[:3, 3]
        cam = (points - eye) @ m[:3, :3]
        px = np.clip(np.floor(w / 2 + focal * cam[:, 0] / -cam[:, 2]).astype(int), 0, w - 1)
        py = np.clip(np.floor(h / 2 - focal * cam[:, 1] / -cam[:, 2]).astype(int), 0, h - 1)
        est = rec[i] if a.colours else gaussian_colours(gs, gs_points, eye)
        seen = vis['vis_%d' % i]
        err = (np.clip(est, 0, 1) - img[py, px, :3])[seen]
        per_view.append(-10 * math.log10((err ** 2).mean()))
        se += (err ** 2).sum()
        count += err.size
    print(json.dumps({'psnr_db_mean_over_views': float(np.mean(per_view)),
                      'psnr_db_pooled': -10 * math.log10(se / count), 'pairs': count // 3,
                      'views': len(per_view)}))


if __name__ == '__main__':
    main()
