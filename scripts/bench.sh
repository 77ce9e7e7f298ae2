#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# scripts/bench.sh — runs the benchmark harness scripts/bench.py (options and method: its --help and docstring).
exec python3 "$(dirname "${BASH_SOURCE[0]}")/bench.py" "$@"
