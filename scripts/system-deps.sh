#!/usr/bin/env bash
# The system tools the tests use, and the one place that lists them (`make test` and .ci/run
# run this): chromium and chromedriver for the report's browser tests, ffmpeg for its .mp4
# videos (tests/test_report.py), from Debian's packages chromium, chromium-driver and ffmpeg.
# Does nothing when all three are on PATH. Otherwise installs the missing packages with apt-get
# when it runs as root on a system with apt-get (as CI does), or stops with the command to run.
set -euo pipefail

# tool on PATH -> the Debian package that provides it
TOOLS=(chromium chromedriver ffmpeg)
PACKAGES=(chromium chromium-driver ffmpeg)

# the packages (or with "tools", the tool names) of the tools missing from PATH
missing() {
    local i out=()
    for i in "${!TOOLS[@]}"; do
        if ! command -v "${TOOLS[$i]}" >/dev/null 2>&1; then
            if [ "${1:-}" = tools ]; then out+=("${TOOLS[$i]}"); else out+=("${PACKAGES[$i]}"); fi
        fi
    done
    echo "${out[*]}"
}

packages=$(missing)
[ -z "$packages" ] && exit 0

if ! command -v apt-get >/dev/null 2>&1; then
    echo "system-deps: the tests need $(missing tools) on PATH and there is no apt-get here;" \
        "install them with this system's package manager (Debian: ${PACKAGES[*]})" >&2
    exit 1
fi
if [ "$EUID" -ne 0 ]; then
    echo "system-deps: the tests need the Debian packages $packages; run:" \
        "sudo apt-get update -qq && sudo apt-get install -y -qq $packages" >&2
    exit 1
fi

echo "system-deps: installing $packages (apt-get)" >&2
export DEBIAN_FRONTEND=noninteractive
apt-get update -qq
# shellcheck disable=SC2086  # $packages: one word per package
apt-get install -y -qq $packages
if [ -n "$(missing)" ]; then
    echo "system-deps: apt-get installed $packages but $(missing tools) is still not on PATH" >&2
    exit 1
fi
