#!/bin/sh
# Installs Chromium from Debian's packages (when it is missing) and runs the test that opens a
# comparison's report.html in it headless, screenshots it and checks the figures rendered.
# Usage: tools/report/check-html.sh   (from anywhere in the repository; needs root or sudo
# for the installation, nothing for the test once Chromium is there)
set -eu
cd "$(dirname "$0")/../.."
if ! command -v chromium >/dev/null 2>&1 && ! command -v chromium-browser >/dev/null 2>&1; then
    if [ "$(id -u)" -eq 0 ]; then SUDO=""; else SUDO="sudo"; fi
    $SUDO apt-get update
    # Fonts too, so the screenshots show lettering as a reader would see it.
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y --no-install-recommends \
        chromium fonts-dejavu-core
fi
# The test skips (and says so) without a browser; here one is required, so say if it skipped.
SILOFLOW_REQUIRE_BROWSER=1 cargo test --release --test report_html -- --nocapture
