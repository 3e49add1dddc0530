"""The replay page for a warehouse the service holds: ``GET /v1/warehouses/{id}/view``.

The service's log (the WMS's events and the decisions applied) is turned into the trace
records the replay page reads (``viewer/replay.py``): a robot's departure and its next event
make a travel segment, a load start and the tote loaded a load, a tote arriving at a
station or stored an unload (one tote journey), opened orders from the decisions, an order
done when its last unit is picked. The page reloads itself every few seconds, so it
follows the shift as the WMS reports it.

Every id and name on the page came from a client, so the page is served as
``viewer/replay.py`` renders it (data as escaped JSON, text never markup) and with headers
that keep it so: its Content-Security-Policy (nothing loads, only its own script runs, no
framing), ``nosniff``, and no caching or referrer (the URL may carry the API key).
"""

from __future__ import annotations

from typing import Any

from olsf.simulator import events as ev
from olsf.simulator import instance_io

REFRESH_S = 5


def live_trace(warehouse, entries) -> dict[str, Any]:
    """The warehouse's log (``entries``, all of it) as ``read_trace`` gives a trace: header, events, summary."""
    instance = warehouse.instance
    position = {r.id: (r.x_m, r.y_m) for r in instance.robots}
    home = {t.id: t.loc for t in instance.totes}
    remaining: dict[str, int] = {o.id: sum(line.qty for line in o.lines) for o in instance.orders}
    departed: dict[str, tuple[float, tuple[float, float]]] = {}
    loading: dict[str, float] = {}
    out: list[dict[str, Any]] = []
    moves = 0

    def arrive(robot: str, t: float) -> None:
        if robot in departed:
            t0, to = departed.pop(robot)
            out.append(
                {
                    "type": "travel",
                    "robot": robot,
                    "t_start": t0,
                    "t_end": t,
                    "from": list(position[robot]),
                    "to": list(to),
                }
            )
            position[robot] = to

    for entry in entries:
        for e in entry.events:
            match e:
                case ev.OrderArrived(order=o):
                    remaining[o.id] = sum(line.qty for line in o.lines)
                case ev.RobotDeparted(t=t, robot=r, to=to):
                    arrive(r, t)
                    departed[r] = (t, (float(to[0]), float(to[1])))
                case ev.LoadStarted(t=t, robot=r) | ev.RobotWaiting(t=t, robot=r):
                    arrive(r, t)
                    loading.setdefault(r, t)
                case ev.ToteLoaded(t=t, robot=r, tote=tote):
                    arrive(r, t)
                    out.append(
                        {
                            "type": "load",
                            "robot": r,
                            "tote": tote,
                            "t_start": loading.pop(r, t),
                            "t_end": t,
                            "loc": home.get(tote),
                        }
                    )
                case ev.ToteArrived(t=t, robot=r, tote=tote, station=s):
                    arrive(r, t)
                    out.append({"type": "unload", "robot": r, "tote": tote, "t_start": t, "t_end": t, "station": s})
                    moves += 1
                case ev.ToteStored(t=t, robot=r, tote=tote):
                    arrive(r, t)
                    out.append(
                        {"type": "unload", "robot": r, "tote": tote, "t_start": t, "t_end": t, "loc": home.get(tote)}
                    )
                    moves += 1
                case ev.PickStarted(t=t, station=s, picks=picks):
                    for pick in picks:
                        remaining[pick.order] = remaining.get(pick.order, 0) - pick.qty
                        if remaining[pick.order] <= 0:
                            out.append({"type": "order_done", "t": t, "order": pick.order, "station": s})
                case ev.RobotIdle(t=t, robot=r, at=at):
                    arrive(r, t)
                    position[r] = (float(at[0]), float(at[1]))
        if entry.decision is not None:
            for o in entry.decision.open_orders:
                out.append({"type": "order_open", "t": entry.now_s, "order": o.order, "station": o.station})
    header = {
        "format": "olsf-trace/1",
        "instance": instance_io.to_json(instance),
        "policy": warehouse.policies.primary_name,
    }
    return {"header": header, "events": out, "summary": {"z_final": moves}}


def headers() -> dict[str, str]:
    """The HTTP headers the page is served with."""
    from olsf.viewer.replay import content_security_policy

    return {
        "Content-Security-Policy": content_security_policy() + "; frame-ancestors 'none'",
        "X-Content-Type-Options": "nosniff",
        "Cache-Control": "no-store",
        "Referrer-Policy": "no-referrer",
    }


def page(warehouse, entries) -> str:
    from olsf.viewer.replay import render

    html = render([(live_trace(warehouse, entries), f"{warehouse.id} (live)")])
    return html.replace("<head>", f'<head>\n<meta http-equiv="refresh" content="{REFRESH_S}">', 1)
