"""The numba kernels of the decomposition: select and pack the rows a message carries, unpack them,
fold positions into the box, and the row look-ups of ghost values and sums (by id).

Message rows of a particle exchange are [x v (vt) id type emigrant] in the receiver's image.
"""
from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def _select_pack(x, v, vt, has_vt, ids, types, wlocal, n, d, lo, hi, rc, split, send_lo, send_hi, band_lo_on,
                 band_hi_on, stay_lo, stay_hi, image_lo, image_hi, box, le, delta, U):
    """The messages down and up along axis d, rows [x v (vt) id type emigrant] in the receiver's
    image (emigrants first, then the ghost band); the emigrants that leave (ascending) and those
    that stay as ghosts (still within rc of the face they crossed, where that face has a ghost
    layer: stay_lo / stay_hi)."""
    code = np.zeros(n, np.int8)        # 1 go down, 2 go up, 3 band down, 4 band up
    ngo_lo = ngo_hi = nb_lo = nb_hi = n_stay = 0
    for i in range(n):
        y = x[i, d]
        if split and wlocal[i] > 0.5:
            if send_lo and y < lo:
                code[i] = 1
                ngo_lo += 1
                n_stay += stay_lo and y >= lo - rc
                continue
            if send_hi and y >= hi:
                code[i] = 2
                ngo_hi += 1
                n_stay += stay_hi and y < hi + rc
                continue
        if band_lo_on and y < lo + rc:
            code[i] = 3
            nb_lo += 1
        elif band_hi_on and y >= hi - rc:
            code[i] = 4
            nb_hi += 1
    rows_lo = np.empty(ngo_lo + nb_lo, np.int64)
    rows_hi = np.empty(ngo_hi + nb_hi, np.int64)
    leave = np.empty(ngo_lo + ngo_hi - n_stay, np.int64)
    stay = np.empty(n_stay, np.int64)
    a, b, c, e, q, r = 0, ngo_lo, 0, ngo_hi, 0, 0
    for i in range(n):
        k = code[i]
        if k == 1 or k == 2:
            if k == 1:
                rows_lo[a] = i
                a += 1
                near = stay_lo and x[i, d] >= lo - rc
            else:
                rows_hi[c] = i
                c += 1
                near = stay_hi and x[i, d] < hi + rc
            if near:
                stay[r] = i
                r += 1
            else:
                leave[q] = i
                q += 1
        elif k == 3:
            rows_lo[b] = i
            b += 1
        elif k == 4:
            rows_hi[e] = i
            e += 1
    cols = 12 if has_vt else 9
    c_id = 9 if has_vt else 6
    out = (np.empty((rows_lo.shape[0], cols)), np.empty((rows_hi.shape[0], cols)))
    for side in range(2):
        rows, buf = (rows_lo, out[0]) if side == 0 else (rows_hi, out[1])
        n_go = ngo_lo if side == 0 else ngo_hi
        sign = image_lo if side == 0 else image_hi
        for k in range(rows.shape[0]):
            i = rows[k]
            for t in range(3):
                buf[k, t] = x[i, t]
                buf[k, 3 + t] = v[i, t]
            if has_vt:
                for t in range(3):
                    buf[k, 6 + t] = vt[i, t]
            buf[k, c_id] = ids[i]
            buf[k, c_id + 1] = types[i]
            buf[k, c_id + 2] = 1.0 if k < n_go else 0.0
        if sign != 0.0:       # crossing the box face: the periodic image (and the Lees-Edwards shift)
            for k in range(rows.shape[0]):
                y = buf[k, d] + sign * box[d]
                if k < n_go and y >= box[d]:
                    y = np.nextafter(box[d], 0.0)      # an emigrant just below 0 rounded to L
                buf[k, d] = y
                if le:
                    buf[k, 0] = _sheared_x(buf[k, 0], sign, delta, box[0])
                    buf[k, 3] += sign * U
                    if has_vt:
                        buf[k, 6] += sign * U
    return out[0], out[1], leave, stay, rows_lo, rows_hi


@njit(cache=True)
def _pack_refresh(x, v, rows, cols, d, shift):
    """[x v] (or [x]) of these rows, x shifted by `shift` along d (the receiver's image)."""
    buf = np.empty((rows.shape[0], cols))
    for k in range(rows.shape[0]):
        i = rows[k]
        for t in range(3):
            buf[k, t] = x[i, t]
        buf[k, d] += shift
        if cols == 6:
            for t in range(3):
                buf[k, 3 + t] = v[i, t]
    return buf


@njit(cache=True)
def _unpack_refresh(buf, x, v, rows, cols):
    for k in range(rows.shape[0]):
        i = rows[k]
        for t in range(3):
            x[i, t] = buf[k, t]
        if cols == 6:
            for t in range(3):
                v[i, t] = buf[k, 3 + t]


@njit(inline="always")
def _sheared_x(x0, sign, delta, lx):
    """Flow coordinate of a Lees-Edwards image across y (sign +1 up, -1 down), folded into [0, lx)."""
    xs = x0 + sign * delta
    xs -= lx * np.floor(xs / lx)
    if xs >= lx:
        xs -= lx
    return xs


@njit(cache=True)
def _value_band(x, wlocal, n, d, lo, hi, rc, band_lo_on, band_hi_on):
    """Rows within rc of the lower / upper face along d that are own or came along an axis before d."""
    lo_rows, hi_rows = [], []
    for i in range(n):
        if wlocal[i] < 0.5:
            came = -1                            # the last axis along which the ghost lies outside
            for a in range(3):
                if x[i, a] < lo[a] or x[i, a] >= hi[a]:
                    came = a
            if came >= d:
                continue
        y = x[i, d]
        if band_lo_on and y < lo[d] + rc:
            lo_rows.append(i)
        elif band_hi_on and y >= hi[d] - rc:
            hi_rows.append(i)
    return np.array(lo_rows, np.int64), np.array(hi_rows, np.int64)


@njit(cache=True)
def _assign_by_id(rows, ids_sorted, buf, vals):
    """vals[rows[k]] = buf[m, 1:] for every k with ids_sorted[k] == buf[m, 0] (ids_sorted ascending)."""
    for m in range(buf.shape[0]):
        pid = np.int64(buf[m, 0])
        k = np.searchsorted(ids_sorted, pid)
        while k < ids_sorted.shape[0] and ids_sorted[k] == pid:
            for c in range(vals.shape[1]):
                vals[rows[k], c] = buf[m, 1 + c]
            k += 1


@njit(cache=True)
def _lower_band(x, n, d, top):
    """Rows [0, n) with x[:, d] < top."""
    count = 0
    for i in range(n):
        count += x[i, d] < top
    rows = np.empty(count, np.int64)
    k = 0
    for i in range(n):
        if x[i, d] < top:
            rows[k] = i
            k += 1
    return rows


@njit(cache=True)
def _match_ids(ids, rows, buf):
    """For every buf[m, 0], the one of `rows` with that id (ids unique among them), through an
    open-addressing hash table; None if one is missing."""
    size = 4
    while size < 2 * rows.shape[0]:
        size *= 2
    shift = np.uint64(64 - int(np.log2(size)))
    table = np.full(size, -1, np.int64)
    for r in rows:
        h = np.int64((np.uint64(ids[r]) * np.uint64(0x9E3779B97F4A7C15)) >> shift)
        while table[h] >= 0:
            h = (h + 1) & (size - 1)
        table[h] = r
    out = np.empty(buf.shape[0], np.int64)
    for m in range(buf.shape[0]):
        pid = np.int64(buf[m, 0])
        h = np.int64((np.uint64(pid) * np.uint64(0x9E3779B97F4A7C15)) >> shift)
        while table[h] >= 0 and ids[table[h]] != pid:
            h = (h + 1) & (size - 1)
        if table[h] < 0:
            return None
        out[m] = table[h]
    return out


@njit(cache=True)
def _add_rows(vals, rows, buf, col):
    """vals[rows[m]] += buf[m, col:col + k] (k columns of vals)."""
    for m in range(rows.shape[0]):
        for c in range(vals.shape[1]):
            vals[rows[m], c] += buf[m, col + c]


@njit(cache=True)
def _unpack_append(buf, has_vt, x, v, vt, ids, types, f, wlocal, n0, d, lo, hi):
    """Rows of a `_select_pack` message into the particle arrays from row n0 on; returns the number of
    immigrants (flagged rows, first in the block), or -1 if one lies outside [lo, hi) along d."""
    c = 9 if has_vt else 6
    n_mig = 0
    for k in range(buf.shape[0]):
        i = n0 + k
        for q in range(3):
            x[i, q] = buf[k, q]
            v[i, q] = buf[k, 3 + q]
            f[i, q] = 0.0
        if has_vt:
            for q in range(3):
                vt[i, q] = buf[k, 6 + q]
        ids[i] = np.int64(buf[k, c])
        types[i] = np.int32(buf[k, c + 1])
        immigrant = buf[k, c + 2] > 0.5
        wlocal[i] = 1.0 if immigrant else 0.0
        if immigrant:
            n_mig += 1
            if not lo <= x[i, d] < hi:
                return -1
    return n_mig


@njit(cache=True)
def _fold(x, v, vt, has_vt, axes, box, le, delta, U):
    """Fold positions into [0, L_d) along the axes marked (with the Lees-Edwards shift across y if le)."""
    for i in range(x.shape[0]):
        for d in range(3):
            if not axes[d]:
                continue
            L = box[d]
            y = x[i, d]
            if 0.0 <= y < L:
                continue
            sign = 1.0 if y < 0.0 else -1.0
            y += sign * L
            if y >= L:
                y = np.nextafter(L, 0.0)           # a position just below 0 rounded to L
            x[i, d] = y
            if le and d == 1:
                x[i, 0] = _sheared_x(x[i, 0], sign, delta, box[0])
                v[i, 0] += sign * U
                if has_vt:
                    vt[i, 0] += sign * U
