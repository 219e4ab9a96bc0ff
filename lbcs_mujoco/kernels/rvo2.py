"""RVO2's ORCA, ported: the velocity each agent of an RVO2 simulator picks in one `doStep`.

Source: the RVO2 Library 2.0 (J. van den Berg, S. J. Guy, J. Snape, M. C. Lin, D. Manocha,
"Reciprocal n-body collision avoidance", 2011; Apache-2.0), `Agent.cc` (computeNewVelocity,
linearProgram1/2/3, insertAgentNeighbor, insertObstacleNeighbor), `KdTree.cc`
(buildObstacleTree, queryObstacleTree) and `RVOSimulator.cc` (addObstacle, doStep), as
`pyrvo` ships them. Written anew here in the C++'s order of operations and in its float32, so
that the velocities are pyrvo's to float32 round-off (the tests bound them).

    world = obstacle_world(polygons)            # once: the walls (counter-clockwise vertices)
    rvo_passes(*world, agents, pos, vel, pref, count, time_step, passes)  # velocities in vel

The world (`obstacle_world`, plain Python in float32): RVO2's obstacle vertices, each with its
point and unit direction to the next vertex (`geometry` (q, 4)), its next and previous vertex
and convexity (`links` (q, 3)), and the obstacle k-D tree RVO2 builds, whose splitting adds
vertices where an edge crosses a splitting edge's line (`tree` (q, 3): each node's vertex, its
left and right child, -1 for none; the root is row 0).

One doStep (`rvo_passes` makes `passes` of them from the same positions): for each agent
k < count, with the state every agent had before it,
- its obstacle neighbours: the edges within (time_horizon_obst max_speed + radius) of it that
  it sees from outside (right of the edge's line), found by the tree's traversal and sorted by
  squared distance (ties in the traversal's order);
- its agent neighbours: the max_neighbors nearest agents within neighbor_dist, sorted by
  squared distance (RVO2's insertion, over the agents in index order where RVO2 walks its
  agent tree: only exact ties can order differently);
- the obstacle ORCA lines, then one agent ORCA line per neighbour
  (`line.point = velocity + u / 2`), then linearProgram2 towards the preferred velocity within
  max_speed and, when it fails, linearProgram3 (obstacle lines hard);
then every agent's velocity becomes the one it picked. RVO2 also moves the positions; orca
puts them back before each pass, so here they stay (and the neighbours, which depend on the
positions alone, are found once for all passes).

`agents` (A, AGENT_COLUMNS) float32 per agent: radius, max speed, neighbour distance, max
neighbours, time horizon and obstacle time horizon; `pos`, `vel`, `pref` (A, 2) float32.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .jit import HELPER, INLINE

RADIUS, MAX_SPEED, NEIGHBOR_DIST, MAX_NEIGHBORS, TIME_HORIZON, TIME_HORIZON_OBST = range(6)
AGENT_COLUMNS = 6
PX, PY, DX, DY = range(4)  # geometry's and a line's columns: point, direction
NEXT, PREVIOUS, CONVEX = range(3)  # links' columns
VERTEX, LEFT, RIGHT = range(3)  # tree's columns

F32 = np.float32
ZERO, HALF, ONE = F32(0.0), F32(0.5), F32(1.0)
EPSILON = F32(1e-5)  # RVO_EPSILON
INFINITY = F32(np.inf)


# ---- the world: RVO2's addObstacle and buildObstacleTree, in Python (once per policy) ----

def _left_of(a: tuple, b: tuple, c: tuple) -> np.float32:
    """det(a - c, b - a): > 0 when c is left of the line a -> b (RVO2's leftOf)."""
    return (a[0] - c[0]) * (b[1] - a[1]) - (a[1] - c[1]) * (b[0] - a[0])


def _normalize(x: np.float32, y: np.float32) -> tuple:
    inverse = ONE / np.sqrt(x * x + y * y)
    return x * inverse, y * inverse


def obstacle_world(polygons: list[list[tuple[float, float]]]
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(geometry, links, tree) of RVO2's processed obstacles (module docstring) for the
    polygons, each a list of counter-clockwise vertices, added in order."""
    points: list[tuple] = []
    directions: list[tuple] = []
    nexts: list[int] = []
    previous: list[int] = []
    convex: list[bool] = []
    for polygon in polygons:
        vertices = [(F32(x), F32(y)) for x, y in polygon]
        first, size = len(points), len(vertices)
        if size < 2:
            continue
        for i, vertex in enumerate(vertices):
            after, before = vertices[(i + 1) % size], vertices[i - 1]
            points.append(vertex)
            directions.append(_normalize(after[0] - vertex[0], after[1] - vertex[1]))
            nexts.append(first + (i + 1) % size)
            previous.append(first + (i - 1) % size)
            convex.append(size == 2 or bool(_left_of(before, vertex, after) >= ZERO))
    rows: list[list[int]] = []

    def build(ids: list[int]) -> int:
        """buildObstacleTreeRecursive: the edge splitting the rest most evenly, its node."""
        if not ids:
            return -1
        best, min_left, min_right = 0, len(ids), len(ids)
        for i, edge in enumerate(ids):
            left = right = 0
            a, b = points[edge], points[nexts[edge]]
            for j, other in enumerate(ids):
                if i == j:
                    continue
                j1 = _left_of(a, b, points[other])
                j2 = _left_of(a, b, points[nexts[other]])
                if j1 >= -EPSILON and j2 >= -EPSILON:
                    left += 1
                elif j1 <= EPSILON and j2 <= EPSILON:
                    right += 1
                else:
                    left += 1
                    right += 1
                if ((max(left, right), min(left, right))
                        >= (max(min_left, min_right), min(min_left, min_right))):
                    break
            if ((max(left, right), min(left, right))
                    < (max(min_left, min_right), min(min_left, min_right))):
                best, min_left, min_right = i, left, right
        edge = ids[best]
        a, b = points[edge], points[nexts[edge]]
        left_ids, right_ids = [], []
        for j, other in enumerate(ids):
            if j == best:
                continue
            after = nexts[other]
            j1 = _left_of(a, b, points[other])
            j2 = _left_of(a, b, points[after])
            if j1 >= -EPSILON and j2 >= -EPSILON:
                left_ids.append(other)
            elif j1 <= EPSILON and j2 <= EPSILON:
                right_ids.append(other)
            else:  # split the edge other -> after where it crosses the line a -> b
                p1, p2 = points[other], points[after]
                ab = (b[0] - a[0], b[1] - a[1])
                t = ((ab[0] * (p1[1] - a[1]) - ab[1] * (p1[0] - a[0]))
                     / (ab[0] * (p1[1] - p2[1]) - ab[1] * (p1[0] - p2[0])))
                split = len(points)
                points.append((p1[0] + t * (p2[0] - p1[0]), p1[1] + t * (p2[1] - p1[1])))
                directions.append(directions[other])
                nexts.append(after)
                previous.append(other)
                convex.append(True)
                nexts[other], previous[after] = split, split
                if j1 > ZERO:
                    left_ids.append(other)
                    right_ids.append(split)
                else:
                    right_ids.append(other)
                    left_ids.append(split)
        node = len(rows)
        rows.append([edge, -1, -1])
        rows[node][LEFT] = build(left_ids)
        rows[node][RIGHT] = build(right_ids)
        return node

    build(list(range(len(points))))
    geometry = np.array([[*p, *d] for p, d in zip(points, directions, strict=True)],
                        dtype=np.float32).reshape(-1, 4)
    links = np.array([nexts, previous, convex], dtype=np.int64).T.reshape(-1, 3).copy()
    tree = np.array(rows, dtype=np.int64).reshape(-1, 3)
    return geometry, links, tree


# ---- one agent's neighbours ----

@njit(**HELPER)
def _left_of_point(geometry, links, vertex, px, py):
    """leftOf(vertex, next vertex, (px, py))."""
    after = links[vertex, NEXT]
    ax, ay = geometry[vertex, PX], geometry[vertex, PY]
    return (ax - px) * (geometry[after, PY] - ay) - (ay - py) * (geometry[after, PX] - ax)


@njit(**HELPER)
def obstacle_neighbors(geometry, links, tree, px, py, range_sq, path, sides, found, found_sq):
    """insertObstacleNeighbor over queryObstacleTreeRecursive's traversal, in its order: at
    each node the side of (px, py) first, then the node's edge, then the other side when the
    edge's line is within range (`path` and `sides` hold the nodes on the way down). The
    vertices of the edges in range, nearest first, go into `found`; returns their count."""
    count, top = 0, 0
    node = 0 if tree.shape[0] > 0 else -1
    while True:
        while node >= 0:  # down the agent's side of each node's edge
            side = _left_of_point(geometry, links, tree[node, VERTEX], px, py)
            path[top], sides[top] = node, side
            top += 1
            node = tree[node, LEFT] if side >= ZERO else tree[node, RIGHT]
        if top == 0:
            return count
        top -= 1
        node, side = path[top], sides[top]
        vertex = tree[node, VERTEX]
        after = links[vertex, NEXT]
        ax, ay = geometry[vertex, PX], geometry[vertex, PY]
        ex, ey = geometry[after, PX] - ax, geometry[after, PY] - ay
        if side * side / (ex * ex + ey * ey) >= range_sq:
            node = -1
            continue
        if side < ZERO:  # the agent sees the edge from outside
            r = ((px - ax) * ex + (py - ay) * ey) / (ex * ex + ey * ey)
            if r < ZERO:
                dx, dy = px - ax, py - ay
            elif r > ONE:
                dx, dy = px - geometry[after, PX], py - geometry[after, PY]
            else:
                dx, dy = px - (ax + r * ex), py - (ay + r * ey)
            dist_sq = dx * dx + dy * dy
            if dist_sq < range_sq:
                i = count
                count += 1
                while i != 0 and dist_sq < found_sq[i - 1]:
                    found[i], found_sq[i] = found[i - 1], found_sq[i - 1]
                    i -= 1
                found[i], found_sq[i] = vertex, dist_sq
        node = tree[node, RIGHT] if side >= ZERO else tree[node, LEFT]  # the other side


@njit(**HELPER)
def agent_neighbors(agents, pos, count, k, found, found_sq):
    """insertAgentNeighbor over the agents 0..count-1 but k: the max_neighbors nearest within
    neighbor_dist, nearest first, into `found`; returns their count."""
    limit = np.int64(agents[k, MAX_NEIGHBORS])
    if limit <= 0:
        return 0
    reach = agents[k, NEIGHBOR_DIST]
    range_sq = reach * reach
    size = 0
    for j in range(count):
        if j == k:
            continue
        dx, dy = pos[k, 0] - pos[j, 0], pos[k, 1] - pos[j, 1]
        dist_sq = dx * dx + dy * dy
        if dist_sq < range_sq:
            if size < limit:
                size += 1
            i = size - 1
            while i != 0 and dist_sq < found_sq[i - 1]:
                found[i], found_sq[i] = found[i - 1], found_sq[i - 1]
                i -= 1
            found[i], found_sq[i] = j, dist_sq
            if size == limit:
                range_sq = found_sq[size - 1]
    return size


# ---- the linear programs ----

@njit(**HELPER)
def linear_program1(lines, line_no, radius, opt_x, opt_y, direction_opt, rx, ry):
    """linearProgram1: the optimum on line `line_no` within the speed circle and lines
    0..line_no-1. Returns (feasible, x, y); (False, rx, ry) unchanged when infeasible."""
    lpx, lpy, ldx, ldy = lines[line_no, PX], lines[line_no, PY], lines[line_no, DX], \
        lines[line_no, DY]
    dot = lpx * ldx + lpy * ldy
    discriminant = dot * dot + radius * radius - (lpx * lpx + lpy * lpy)
    if discriminant < ZERO:
        return False, rx, ry
    root = np.sqrt(discriminant)
    t_left, t_right = -dot - root, -dot + root
    for i in range(line_no):
        denominator = ldx * lines[i, DY] - ldy * lines[i, DX]
        numerator = lines[i, DX] * (lpy - lines[i, PY]) - lines[i, DY] * (lpx - lines[i, PX])
        if np.fabs(denominator) <= EPSILON:  # (almost) parallel
            if numerator < ZERO:
                return False, rx, ry
            continue
        t = numerator / denominator
        if denominator >= ZERO:
            if t < t_right:
                t_right = t
        elif t_left < t:
            t_left = t
        if t_left > t_right:
            return False, rx, ry
    if direction_opt:
        t = t_right if opt_x * ldx + opt_y * ldy > ZERO else t_left
    else:
        t = ldx * (opt_x - lpx) + ldy * (opt_y - lpy)
        if t < t_left:
            t = t_left
        elif t > t_right:
            t = t_right
    return True, lpx + t * ldx, lpy + t * ldy


@njit(**HELPER)
def linear_program2(lines, size, radius, opt_x, opt_y, direction_opt):
    """linearProgram2: the optimum within the speed circle and lines 0..size-1. Returns
    (the first line it failed at, size when none; x, y)."""
    if direction_opt:
        rx, ry = opt_x * radius, opt_y * radius
    elif opt_x * opt_x + opt_y * opt_y > radius * radius:
        inverse = ONE / np.sqrt(opt_x * opt_x + opt_y * opt_y)
        rx, ry = opt_x * inverse * radius, opt_y * inverse * radius
    else:
        rx, ry = opt_x, opt_y
    for i in range(size):
        if lines[i, DX] * (lines[i, PY] - ry) - lines[i, DY] * (lines[i, PX] - rx) > ZERO:
            feasible, rx, ry = linear_program1(lines, i, radius, opt_x, opt_y, direction_opt,
                                               rx, ry)
            if not feasible:
                return i, rx, ry
    return size, rx, ry


@njit(**HELPER)
def linear_program3(lines, size, obstacle_lines, begin, radius, rx, ry, projected):
    """linearProgram3: from line `begin` on, the velocity that least violates the agent
    lines, the obstacle lines kept hard. Returns (x, y)."""
    distance = ZERO
    for i in range(begin, size):
        pix, piy, dix, diy = lines[i, PX], lines[i, PY], lines[i, DX], lines[i, DY]
        if dix * (piy - ry) - diy * (pix - rx) > distance:
            count = obstacle_lines
            projected[:obstacle_lines] = lines[:obstacle_lines]
            for j in range(obstacle_lines, i):
                pjx, pjy, djx, djy = lines[j, PX], lines[j, PY], lines[j, DX], lines[j, DY]
                determinant = dix * djy - diy * djx
                if np.fabs(determinant) <= EPSILON:  # parallel
                    if dix * djx + diy * djy > ZERO:
                        continue
                    qx, qy = HALF * (pix + pjx), HALF * (piy + pjy)
                else:
                    scale = (djx * (piy - pjy) - djy * (pix - pjx)) / determinant
                    qx, qy = pix + scale * dix, piy + scale * diy
                ex, ey = djx - dix, djy - diy
                inverse = ONE / np.sqrt(ex * ex + ey * ey)
                projected[count, PX], projected[count, PY] = qx, qy
                projected[count, DX], projected[count, DY] = ex * inverse, ey * inverse
                count += 1
            failed, x, y = linear_program2(projected, count, radius, -diy, dix, True)
            if failed >= count:  # else round-off: keep the result
                rx, ry = x, y
            distance = dix * (piy - ry) - diy * (pix - rx)
    return rx, ry


# ---- one agent's ORCA lines and new velocity ----

@njit(**HELPER)
def _push_line(lines, size, px, py, dx, dy):
    lines[size, PX], lines[size, PY], lines[size, DX], lines[size, DY] = px, py, dx, dy
    return size + 1


@njit(**INLINE)
def _legs(rx, ry, dist_sq, radius, radius_sq) -> tuple:
    """(left leg x, y, right leg x, y): the directions tangent to the agent's disk from the
    vertex at r = (rx, ry) from it, |r|^2 = dist_sq (RVO2's computeNewVelocity)."""
    leg = np.sqrt(dist_sq - radius_sq)
    inverse = ONE / dist_sq
    return ((rx * leg - ry * radius) * inverse, (rx * radius + ry * leg) * inverse,
            (rx * leg + ry * radius) * inverse, (-rx * radius + ry * leg) * inverse)


@njit(**HELPER)
def obstacle_lines(geometry, links, near, near_count, px, py, vx, vy, radius, horizon_obst,
                   lines):
    """computeNewVelocity's obstacle ORCA lines of an agent at (px, py) moving at (vx, vy),
    for its obstacle neighbours `near`; returns how many it wrote into `lines`."""
    inv = ONE / horizon_obst
    size = 0
    for i in range(near_count):
        o1 = near[i]
        o2 = links[o1, NEXT]
        r1x, r1y = geometry[o1, PX] - px, geometry[o1, PY] - py
        r2x, r2y = geometry[o2, PX] - px, geometry[o2, PY] - py
        covered = False
        for j in range(size):
            ljx, ljy, djx, djy = lines[j, PX], lines[j, PY], lines[j, DX], lines[j, DY]
            if ((inv * r1x - ljx) * djy - (inv * r1y - ljy) * djx - inv * radius >= -EPSILON
                    and (inv * r2x - ljx) * djy - (inv * r2y - ljy) * djx - inv * radius
                    >= -EPSILON):
                covered = True
                break
        if covered:
            continue
        dist_sq1, dist_sq2 = r1x * r1x + r1y * r1y, r2x * r2x + r2y * r2y
        radius_sq = radius * radius
        ox, oy = geometry[o2, PX] - geometry[o1, PX], geometry[o2, PY] - geometry[o1, PY]
        s = (-r1x * ox + -r1y * oy) / (ox * ox + oy * oy)
        ex, ey = -r1x - s * ox, -r1y - s * oy
        dist_sq_line = ex * ex + ey * ey
        if s < ZERO and dist_sq1 <= radius_sq:  # collision with the left vertex
            if links[o1, CONVEX]:
                inverse = ONE / np.sqrt(r1y * r1y + r1x * r1x)
                size = _push_line(lines, size, ZERO, ZERO, -r1y * inverse, r1x * inverse)
            continue
        if s > ONE and dist_sq2 <= radius_sq:  # collision with the right vertex
            if links[o2, CONVEX] and r2x * geometry[o2, DY] - r2y * geometry[o2, DX] >= ZERO:
                inverse = ONE / np.sqrt(r2y * r2y + r2x * r2x)
                size = _push_line(lines, size, ZERO, ZERO, -r2y * inverse, r2x * inverse)
            continue
        if s >= ZERO and s <= ONE and dist_sq_line <= radius_sq:  # collision with the edge
            size = _push_line(lines, size, ZERO, ZERO, -geometry[o1, DX], -geometry[o1, DY])
            continue
        # no collision: the legs (both from one vertex when seen obliquely)
        if s < ZERO and dist_sq_line <= radius_sq:
            if not links[o1, CONVEX]:
                continue
            o2 = o1
            llx, lly, rlx, rly = _legs(r1x, r1y, dist_sq1, radius, radius_sq)
        elif s > ONE and dist_sq_line <= radius_sq:
            if not links[o2, CONVEX]:
                continue
            o1 = o2
            llx, lly, rlx, rly = _legs(r2x, r2y, dist_sq2, radius, radius_sq)
        else:
            if links[o1, CONVEX]:
                llx, lly, _, _ = _legs(r1x, r1y, dist_sq1, radius, radius_sq)
            else:
                llx, lly = -geometry[o1, DX], -geometry[o1, DY]
            if links[o2, CONVEX]:
                _, _, rlx, rly = _legs(r2x, r2y, dist_sq2, radius, radius_sq)
            else:
                rlx, rly = geometry[o1, DX], geometry[o1, DY]
        # a leg never points into the neighbouring edge at a convex vertex
        before = links[o1, PREVIOUS]
        left_foreign = right_foreign = False
        if links[o1, CONVEX] and llx * -geometry[before, DY] - lly * -geometry[before, DX] >= ZERO:
            llx, lly = -geometry[before, DX], -geometry[before, DY]
            left_foreign = True
        if links[o2, CONVEX] and rlx * geometry[o2, DY] - rly * geometry[o2, DX] <= ZERO:
            rlx, rly = geometry[o2, DX], geometry[o2, DY]
            right_foreign = True
        lcx, lcy = inv * (geometry[o1, PX] - px), inv * (geometry[o1, PY] - py)
        rcx, rcy = inv * (geometry[o2, PX] - px), inv * (geometry[o2, PY] - py)
        cx, cy = rcx - lcx, rcy - lcy
        t = HALF if o1 == o2 else ((vx - lcx) * cx + (vy - lcy) * cy) / (cx * cx + cy * cy)
        t_left = (vx - lcx) * llx + (vy - lcy) * lly
        t_right = (vx - rcx) * rlx + (vy - rcy) * rly
        offset = radius * inv
        if (t < ZERO and t_left < ZERO) or (o1 == o2 and t_left < ZERO and t_right < ZERO):
            wx, wy = vx - lcx, vy - lcy  # the left cut-off circle
            inverse = ONE / np.sqrt(wx * wx + wy * wy)
            wx, wy = wx * inverse, wy * inverse
            size = _push_line(lines, size, lcx + offset * wx, lcy + offset * wy, wy, -wx)
            continue
        if t > ONE and t_right < ZERO:
            wx, wy = vx - rcx, vy - rcy  # the right cut-off circle
            inverse = ONE / np.sqrt(wx * wx + wy * wy)
            wx, wy = wx * inverse, wy * inverse
            size = _push_line(lines, size, rcx + offset * wx, rcy + offset * wy, wy, -wx)
            continue
        if t < ZERO or t > ONE or o1 == o2:
            dist_sq_cutoff = INFINITY
        else:
            ex, ey = vx - (lcx + t * cx), vy - (lcy + t * cy)
            dist_sq_cutoff = ex * ex + ey * ey
        if t_left < ZERO:
            dist_sq_left = INFINITY
        else:
            ex, ey = vx - (lcx + t_left * llx), vy - (lcy + t_left * lly)
            dist_sq_left = ex * ex + ey * ey
        if t_right < ZERO:
            dist_sq_right = INFINITY
        else:
            ex, ey = vx - (rcx + t_right * rlx), vy - (rcy + t_right * rly)
            dist_sq_right = ex * ex + ey * ey
        if dist_sq_cutoff <= dist_sq_left and dist_sq_cutoff <= dist_sq_right:
            dx, dy = -geometry[o1, DX], -geometry[o1, DY]  # the cut-off line
            size = _push_line(lines, size, lcx + offset * -dy, lcy + offset * dx, dx, dy)
            continue
        if dist_sq_left <= dist_sq_right:  # the left leg
            if left_foreign:
                continue
            size = _push_line(lines, size, lcx + offset * -lly, lcy + offset * llx, llx, lly)
            continue
        if right_foreign:  # the right leg
            continue
        dx, dy = -rlx, -rly
        size = _push_line(lines, size, rcx + offset * -dy, rcy + offset * dx, dx, dy)
    return size


@njit(**HELPER)
def agent_lines(agents, pos, vel, k, near, near_count, time_step, lines, size):
    """computeNewVelocity's agent ORCA lines of agent k for its agent neighbours `near`,
    after the `size` lines already in `lines`; returns the new size."""
    px, py, vx, vy = pos[k, 0], pos[k, 1], vel[k, 0], vel[k, 1]
    radius = agents[k, RADIUS]
    inv = ONE / agents[k, TIME_HORIZON]
    for i in range(near_count):
        other = near[i]
        rpx, rpy = pos[other, 0] - px, pos[other, 1] - py
        rvx, rvy = vx - vel[other, 0], vy - vel[other, 1]
        dist_sq = rpx * rpx + rpy * rpy
        combined = radius + agents[other, RADIUS]
        combined_sq = combined * combined
        if dist_sq > combined_sq:  # no collision
            wx, wy = rvx - inv * rpx, rvy - inv * rpy
            w_sq = wx * wx + wy * wy
            dot = wx * rpx + wy * rpy
            if dot < ZERO and dot * dot > combined_sq * w_sq:  # the cut-off circle
                w_length = np.sqrt(w_sq)
                inverse = ONE / w_length
                uwx, uwy = wx * inverse, wy * inverse
                dx, dy = uwy, -uwx
                scale = combined * inv - w_length
                ux, uy = scale * uwx, scale * uwy
            else:  # the legs
                leg = np.sqrt(dist_sq - combined_sq)
                inverse = ONE / dist_sq
                if rpx * wy - rpy * wx > ZERO:
                    dx = (rpx * leg - rpy * combined) * inverse
                    dy = (rpx * combined + rpy * leg) * inverse
                else:
                    dx = -(rpx * leg + rpy * combined) * inverse
                    dy = -(-rpx * combined + rpy * leg) * inverse
                along = rvx * dx + rvy * dy
                ux, uy = along * dx - rvx, along * dy - rvy
        else:  # collision: the cut-off circle of one time step
            inv_step = ONE / time_step
            wx, wy = rvx - inv_step * rpx, rvy - inv_step * rpy
            w_length = np.sqrt(wx * wx + wy * wy)
            inverse = ONE / w_length
            uwx, uwy = wx * inverse, wy * inverse
            dx, dy = uwy, -uwx
            scale = combined * inv_step - w_length
            ux, uy = scale * uwx, scale * uwy
        size = _push_line(lines, size, vx + HALF * ux, vy + HALF * uy, dx, dy)
    return size


@njit(**HELPER)
def rvo_passes(geometry, links, tree, agents, pos, vel, pref, count, time_step, passes):
    """`passes` RVO2 doSteps of agents 0..count-1 from the same positions (module
    docstring), each from the velocities the last chose; the last ones in `vel`. The
    neighbours depend on the positions and ranges only, so they are found once."""
    q = geometry.shape[0]
    most = 0
    for k in range(count):
        most = max(most, np.int64(agents[k, MAX_NEIGHBORS]))
    capacity = q + most + 1
    path = np.empty(tree.shape[0] + 1, dtype=np.int64)
    sides = np.empty(tree.shape[0] + 1, dtype=np.float32)
    found_sq = np.empty(capacity, dtype=np.float32)
    near_obstacles = np.empty((count, q + 1), dtype=np.int64)
    near_agents = np.empty((count, most + 1), dtype=np.int64)
    n_obstacles = np.empty(count, dtype=np.int64)
    n_agents = np.empty(count, dtype=np.int64)
    for k in range(count):
        reach = agents[k, TIME_HORIZON_OBST] * agents[k, MAX_SPEED] + agents[k, RADIUS]
        n_obstacles[k] = obstacle_neighbors(geometry, links, tree, pos[k, 0], pos[k, 1],
                                            reach * reach, path, sides, near_obstacles[k],
                                            found_sq)
        n_agents[k] = agent_neighbors(agents, pos, count, k, near_agents[k], found_sq)
    lines = np.empty((capacity, 4), dtype=np.float32)
    projected = np.empty((capacity, 4), dtype=np.float32)
    chosen = np.empty((count, 2), dtype=np.float32)
    for _ in range(passes):
        for k in range(count):
            radius, speed = agents[k, RADIUS], agents[k, MAX_SPEED]
            size = obstacle_lines(geometry, links, near_obstacles[k], n_obstacles[k], pos[k, 0],
                                  pos[k, 1], vel[k, 0], vel[k, 1], radius,
                                  agents[k, TIME_HORIZON_OBST], lines)
            hard = size
            size = agent_lines(agents, pos, vel, k, near_agents[k], n_agents[k], time_step,
                               lines, size)
            failed, rx, ry = linear_program2(lines, size, speed, pref[k, 0], pref[k, 1], False)
            if failed < size:
                rx, ry = linear_program3(lines, size, hard, failed, speed, rx, ry, projected)
            chosen[k, 0], chosen[k, 1] = rx, ry
        vel[:count] = chosen
