#!/usr/bin/env bash
# The longest functions of the library, the command line and the Python module, in lines as
# Universal Ctags counts them (first to last line, lambdas apart). Usage:
#   scripts/function-lengths.sh [MIN_LINES (default 60)] [TREE (default: this one)]
# docs/architecture.md holds the limit (about 80 lines) and its exceptions.
set -euo pipefail
MIN=${1:-60}
TREE=${2:-$(dirname "$0")/..}
cd "$TREE"
ctags --fields=+ne --kinds-c++=f -o - -R src apps python/src |
  awk -F'\t' -v min="$MIN" '
    $1 !~ /^__anon/ {
      line = ""; end = "";
      for (i = 4; i <= NF; ++i) {
        if ($i ~ /^line:/) line = substr($i, 6);
        if ($i ~ /^end:/) end = substr($i, 5);
      }
      if (line != "" && end != "" && end - line + 1 >= min) printf "%4d  %s  %s:%s\n", end - line + 1, $1, $2, line;
    }' |
  sort -rn
