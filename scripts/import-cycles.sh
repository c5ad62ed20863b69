#!/bin/bash
# For each pair of files of src/driving, report when both import each other
# (`super::NAME` or `crate::driving::NAME` anywhere outside comments). Files of
# library/ count as library (its submodules). With NOTESTS=1, each file's
# trailing `#[cfg(test)] mod tests` is left out.
cd "$1/src/driving"
mods=$(ls *.rs | sed 's/\.rs$//' | grep -v '^mod$')
body() { if [ "$NOTESTS" = 1 ]; then awk '/^#\[cfg\(test\)\]$/{t=1} /^mod tests|^pub\(crate\) mod tests/{if(t)exit} {if(!/^#\[cfg\(test\)\]$/)t=0; print}' "$1"; else cat "$1"; fi; }
deps() {
  { body $1.rs; [ "$1" = library ] && for f in library/*.rs; do body $f; done; } \
    | grep -v '^\s*//' | grep -oE '(super|crate::driving)::[a-z_]+' | sed -E 's/.*:://' | sort -u
}
found=0
for a in $mods; do for b in $mods; do
  [[ "$a" < "$b" ]] || continue
  if deps $a | grep -qx $b && deps $b | grep -qx $a; then echo "CYCLE: $a <-> $b"; found=1; fi
done; done
[ $found = 0 ] && echo "no pair of driving/ files imports each other"
