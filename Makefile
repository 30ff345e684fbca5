# Person-following telepresence robot: the make targets a newcomer needs.
SHELL := /bin/bash
ENV   := source scripts/env.sh &&

.PHONY: help setup demo test lint firmware bench report compare ranging follow-sim selftest-sim faults soak bench-operator two-hosts-bench clean
help:        ## list the targets
	@grep -E '^[a-z-]+:.*##' $(MAKEFILE_LIST) | sed 's/:.*##/\t/' | column -t -s $$'\t'

setup:       ## install everything on a fresh Debian 12 (idempotent, quick when current)
	@bash scripts/setup.sh

demo: setup  ## replay the bundled bag through the real nodes; prints per-frame commands, writes results/demo/
	@$(ENV) python scripts/demo.py

test: setup  ## lint, then the whole test suite (unit, ROS, firmware)
	@$(ENV) ruff check . && ruff format --check --quiet . 2>/dev/null || { echo "ruff: see above"; exit 1; }
	@$(ENV) python -m pytest

report: setup ## the paper's experiments from the bags: Table 2, Fig. 7-10, tracking; results/report/
	@$(ENV) python scripts/report.py

compare: setup ## every detector on the same frames (sweep, recall/FP, close-range, ms): results/compare/, docs/
	@$(ENV) python -m person_following.tools.compare --docs docs

ranging: setup ## the target's range error per person and distance on every ranging bag, three calibrations, and the paper's mode with a ball held up (~6 min)
	@$(ENV) python -m person_following.tools.ranging

lint: setup  ## ruff only
	@$(ENV) ruff check . && ruff format --check .

firmware:    ## build the Mega firmware and the simulator (make -C arduino)
	@$(MAKE) -s -C arduino all

bench: setup ## time the node's per-frame work against the paper's pipeline (BENCH_FRAMES=bags/walk.bag)
	@$(ENV) rosrun person_following bench --compare $${BENCH_FRAMES:-bags/walk.bag}

bench-operator: setup ## the operator page: detector fps/CPU with 0, 5 JPEG and 3 call clients, bytes/s, stamp->display latency by JPEG and WebRTC, sound round trip; docs/operator_page.jpg
	@$(ENV) python scripts/operator_bench.py --rounds 3 --screenshot docs/operator_page.jpg

follow-sim: setup ## closed loop through the real chain, every scenario x both controllers (~8 min; SCENARIOS=, CONTROLLERS= pick), results/follow_sim/
	@$(ENV) python scripts/follow_sim_report.py $(if $(SCENARIOS),--scenarios $(SCENARIOS)) $(if $(CONTROLLERS),--controllers $(CONTROLLERS))

selftest-sim: setup ## the bring-up self-test on the simulated Mega (FAULTS="--invert-motor left" adds a wiring fault); docs/selftest_step_response.png
	@bash scripts/selftest_sim.sh _plot:=docs/selftest_step_response.png

faults: setup ## inject link faults (corrupted handshakes, command bursts, a roscore restart, NaN commands) into the running chain and print what the wheels did (~2 min)
	@set -o pipefail; $(ENV) python -m pytest -s -q tests/ros/test_navbot_e2e.py tests/ros/test_master_restart.py tests/firmware/test_firmware.py -k "handshake or burst or master or far_beyond or drive_stop" 2>&1 | grep -E "corrupted one|burst at|roscore killed|mixed good|after the last|NaN twist|navbot shutdown| passed| failed"

MINUTES ?= 30
soak: setup  ## MINUTES (30) of following, both controllers, seeded random faults, invariants checked all the time (SEED= replays); results/soak/table.md
	@$(ENV) python scripts/soak.py --minutes $(MINUTES) $(if $(SEED),--seed $(SEED))

two-hosts-bench: setup ## root: robot and station in network namespaces vs one host: image KB/s, frame->command latency
	@$(ENV) python scripts/two_hosts_bench.py $(if $(SECONDS_PER_RUN),--seconds $(SECONDS_PER_RUN))

clean:       ## remove build outputs (keeps .venv)
	rm -rf catkin_ws/build catkin_ws/devel results
	-$(MAKE) -s -C arduino clean
