"""The live line inside a synthesis: solves and controller steps reach the terminal's progress line."""

import logging

import control as ct

from ulmlpv.experiments import live
from ulmlpv.experiments.parallel import _LiveColumn, process_pool
from ulmlpv.synthesis import hinfsyn


def _mixed_sensitivity():
    s = ct.tf("s")
    G = 200 / ((10 * s + 1) * (0.05 * s + 1) ** 2)
    W1 = (s / 1.5 + 10) / (s + 1e-3)
    return ct.augw(ct.ss(G), ct.ss(W1), ct.ss(ct.tf(1, 1)))


def test_a_synthesis_logs_its_solves_and_its_verified_step(caplog):
    with caplog.at_level(logging.INFO, logger=live.SYNTHESIS_LOGGER):
        hinfsyn(_mixed_sensitivity(), 1, 1, method="lmi")
    messages = [r.getMessage() for r in caplog.records if r.name == live.SYNTHESIS_LOGGER]
    assert any(m.split(" solve ")[0].endswith("gamma") and " solve 1: " in m for m in messages), messages
    assert any(m.startswith("optimum gamma 1.36") for m in messages), messages
    assert any(m.startswith("step ") and m.endswith(" verified") for m in messages), messages


def test_the_gamma_iteration_logs_its_bisection_and_its_verified_step(caplog):
    with caplog.at_level(logging.INFO, logger=live.SYNTHESIS_LOGGER):
        hinfsyn(_mixed_sensitivity(), 1, 1)
    messages = [r.getMessage() for r in caplog.records if r.name == live.SYNTHESIS_LOGGER]
    assert any(m.startswith("riccati bisection: ") and "optimum gamma 1.36" in m for m in messages), messages
    assert any(m.startswith("step riccati_central: ") and m.endswith(" verified") for m in messages), messages


def test_posts_show_the_newest_message_and_go_with_their_design():
    log = logging.getLogger(live.SYNTHESIS_LOGGER)
    level = log.level
    with live.board(True) as folder:
        assert live.current() == folder and live.newest(folder) is None
        with live.posting("lpv_ulm"):
            log.info("gamma solve %d: solved", 1)
            assert live.newest(folder) == "lpv_ulm: gamma solve 1: solved"
            assert _LiveColumn(folder).render(None).plain == "lpv_ulm: gamma solve 1: solved"
        assert live.newest(folder) is None  # the design ended: its post is gone
    assert not folder.exists() and live.current() is None and log.level == level and not log.handlers


def test_nothing_is_posted_without_a_board(tmp_path):
    with live.board(False) as folder:
        assert folder is None
        with live.posting("lpv_ulm"):
            logging.getLogger(live.SYNTHESIS_LOGGER).info("gamma solve 1: solved")
    assert not logging.getLogger(live.SYNTHESIS_LOGGER).handlers


def test_pool_workers_post_to_the_commands_board():
    with live.board(True) as folder, process_pool(2) as pool:
        assert pool.submit(live.current).result(timeout=60) == folder
    with process_pool(2) as pool:
        assert pool.submit(live.current).result(timeout=60) is None
