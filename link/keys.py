"""The Zenoh key space of xilbench (one place, so nodes, controller and tests agree).

``xil/alive/node/<role>``       liveliness: a node is up and waiting for a run
``xil/ctl/hello/<role>``        controller → waiting node: HELLO with the run plan
``xil/<run>/alive/<who>``       liveliness during a run (``I``, ``II``, ``ctl``)
``xil/<run>/ctl/<who>``         READY / DONE / ABORT from a node; START / STOP / ABORT from ``ctl``
``xil/<run>/c/demand``          I → II coupling records
``xil/<run>/c/feedback``        II → I coupling records
``xil/<run>/c/echo``            II → I echoes of demand records (roundtrip per packet)
``xil/<run>/data/<role>/<tbl>`` TABLE batches (signals, link, health) for any subscriber
"""

from __future__ import annotations


def node_alive(role: str) -> str:
    return f"xil/alive/node/{role}"


def hello(role: str) -> str:
    return f"xil/ctl/hello/{role}"


def run_alive(run_id: str, who: str) -> str:
    return f"xil/{run_id}/alive/{who}"


def run_ctl(run_id: str, who: str) -> str:
    return f"xil/{run_id}/ctl/{who}"


def coupling(run_id: str, name: str) -> str:
    return f"xil/{run_id}/c/{name}"


def data(run_id: str, role: str, table: str) -> str:
    return f"xil/{run_id}/data/{role}/{table}"


def run_all(run_id: str) -> str:
    return f"xil/{run_id}/**"
