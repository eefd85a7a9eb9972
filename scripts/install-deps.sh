#!/usr/bin/env bash
# Installs the Debian packages the build and the tests need, only those missing.
set -euo pipefail
# iproute2: the tests between hosts make network namespaces (`ip netns`, tests/src/hosts.rs).
# chromium: the web viewer's browser test (tests/tests/web_viewer.rs) drives it headless.
pkgs=(libopencv-dev clang libclang-dev opencv-doc python3-opencv python3-numpy iproute2 chromium)
missing=()
for p in "${pkgs[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if ((${#missing[@]})); then
  echo "installing: ${missing[*]}" >&2
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi

# Playwright for Python drives that chromium (tests/web/check_viewer.py); it uses Debian's
# chromium, so no browser download (`playwright install`) is needed.
PLAYWRIGHT_VERSION=1.65.2
if ! python3 -c 'import playwright.sync_api' 2>/dev/null; then
  echo "installing: playwright==$PLAYWRIGHT_VERSION (PyPI)" >&2
  python3 -m pip --version >/dev/null 2>&1 || {
    SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends python3-pip
  }
  PIP_ROOT_USER_ACTION=ignore python3 -m pip install --quiet --disable-pip-version-check \
    "playwright==$PLAYWRIGHT_VERSION" ||
    PIP_ROOT_USER_ACTION=ignore python3 -m pip install --quiet --disable-pip-version-check \
      --break-system-packages "playwright==$PLAYWRIGHT_VERSION"
fi

# The readers the export and ROS 2 tests check our files and topics with, none written here
# (tests/tests/export.rs, tests/python/): rosbags and mcap-ros2-support read the rosbag2 file,
# pyarrow and pandas the Parquet and CSV tables, eclipse-zenoh subscribes to the live topics
# as a Zenoh peer; matplotlib draws the guide's picture of an exported run.
PY_READERS=("rosbags==0.11.9" "mcap-ros2-support==0.6.0" "pyarrow==26.0.1" "pandas==3.1.1"
            "eclipse-zenoh==1.10.2" "matplotlib==3.11.2")
if ! python3 -c 'import rosbags, mcap_ros2, pyarrow, pandas, zenoh, matplotlib' 2>/dev/null; then
  echo "installing: ${PY_READERS[*]} (PyPI)" >&2
  python3 -m pip --version >/dev/null 2>&1 || {
    SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends python3-pip
  }
  PIP_ROOT_USER_ACTION=ignore python3 -m pip install --quiet --disable-pip-version-check \
    "${PY_READERS[@]}" ||
    PIP_ROOT_USER_ACTION=ignore python3 -m pip install --quiet --disable-pip-version-check \
      --break-system-packages "${PY_READERS[@]}"
fi
