#!/usr/bin/env bash
# The offline image build: the zencomp image with no registry at all. It makes a Debian base
# image (python3, venv, pip) with debootstrap and `docker import`, its runtime twin without
# package tools for the final stage, then the image itself on them.
#
#   sudo bash .ci/base-image.sh [IMAGE_TAG] [BASE_TAG]
#
# Tags: IMAGE_TAG (or $ZENCOMP_IMAGE; default zencomp:latest) and BASE_TAG (or
# $ZENCOMP_BASE_IMAGE; default zencomp-base:local, its twin <name>-runtime:<tag>). A tag
# that already names an image (someone else's build, on a shared machine) is taken over,
# and the old zencomp image removed unless a container uses it: the script warns first,
# naming the tag and the old image; build under tags of your own to keep theirs.
# Root is needed only while a base is made (debootstrap and chroot). A base is made again
# when its inputs change (the Debian release, the mirror, its recipe below), never silently
# reused otherwise; the build's intermediate images are removed. The Debian release and
# package mirror are read from this machine's own apt configuration.
set -euo pipefail
cd "$(dirname "$0")/.."

root="" rt=""
trap 'rm -rf ${root:+"$root"} ${rt:+"$rt"}' EXIT
image_tag=${1:-${ZENCOMP_IMAGE:-zencomp:latest}}
base_tag=${2:-${ZENCOMP_BASE_IMAGE:-zencomp-base:local}}
warn_replacing() {  # TAG WHAT-HAPPENS-TO-THE-OLD-IMAGE
    local old
    old=$(docker image inspect --format '{{.Id}} (created {{.Created}})' "$1" 2>/dev/null) || return 0
    echo "warning: $1 already names image $old; this build takes the tag over and $2." \
        "To keep it, build under tags of your own: .ci/base-image.sh IMAGE_TAG BASE_TAG," \
        "or set ZENCOMP_IMAGE and ZENCOMP_BASE_IMAGE" >&2
}
warn_replacing "$image_tag" "removes the old image unless a container uses it"
# bump when the base's making below changes: the label on a base says what made it
recipe="minbase python3,python3-venv,python3-pip,ca-certificates; docs, man, locales dropped; v2"

. /etc/os-release
release=${VERSION_CODENAME:?cannot tell the Debian release from /etc/os-release}

mirror_from_apt() {
    # deb822 sources first (URIs: ... with Suites: containing the release), then one-line lists
    local f
    for f in /etc/apt/sources.list.d/*.sources; do
        [ -f "$f" ] || continue
        awk -v rel="$release" '
            /^URIs:/   { uri = $2 }
            /^Suites:/ { for (i = 2; i <= NF; i++) if ($i == rel) found = uri }
            /^$/       { if (found) { print found; exit } uri = "" }
            END        { if (found) print found }' "$f" | head -n 1
    done
    cat /etc/apt/sources.list /etc/apt/sources.list.d/*.list 2>/dev/null \
        | awk -v rel="$release" '$1 == "deb" && $3 == rel { print $2; exit }' || true
}
mirror=$(mirror_from_apt | grep -v security | head -n 1 || true)
[ -n "$mirror" ] || { echo "no apt mirror for $release found in /etc/apt" >&2; exit 1; }

inputs=$(printf '%s|%s|%s' "$release" "$mirror" "$recipe" | sha256sum | cut -c1-16)
label() { docker image inspect --format "{{ index .Config.Labels \"zencomp.inputs\" }}" "$1" 2>/dev/null || true; }
needs_root() {
    [ "$(id -u)" = 0 ] || { echo "making $1 needs root (debootstrap, chroot): run with sudo" >&2; exit 1; }
}
if [ "$(label "$base_tag")" = "$inputs" ]; then
    echo "base $base_tag: inputs unchanged ($inputs), reused" >&2
else
    warn_replacing "$base_tag" "leaves the old one untagged (its inputs differ from this build's)"
    needs_root "$base_tag"
    command -v debootstrap >/dev/null || { apt-get update -qq && apt-get install -y -qq debootstrap; }
    root=$(mktemp -d)
    echo "debootstrap $release from $mirror into $root" >&2
    debootstrap --variant=minbase --include=python3,python3-venv,python3-pip,ca-certificates \
        "$release" "$root" "$mirror" >&2
    # documentation, manual pages and message translations are never read in a container
    rm -rf "$root"/var/cache/apt/archives/*.deb "$root"/var/lib/apt/lists/* \
        "$root"/usr/share/doc/* "$root"/usr/share/man/* "$root"/usr/share/info/* \
        "$root"/usr/share/locale/*
    tar -C "$root" -c . | docker import --change "LABEL zencomp.inputs=$inputs" \
        --change 'ENV LANG=C.UTF-8' --change 'CMD ["python3"]' - "$base_tag" >&2
fi

# the image's final stage runs on the base without pip, setuptools and venv (28 MB that only
# the build stage uses), made from the base itself
runtime_tag="${base_tag%:*}-runtime:${base_tag##*:}"
twin_inputs=$(docker image inspect --format '{{.Id}}' "$base_tag" | sha256sum | cut -c1-16)
if [ "$(label "$runtime_tag")" = "$twin_inputs" ]; then
    echo "runtime base $runtime_tag: made from this $base_tag, reused" >&2
else
    warn_replacing "$runtime_tag" "leaves the old one untagged (made from another $base_tag)"
    needs_root "$runtime_tag"
    rt=$(mktemp -d)
    cid=$(docker create "$base_tag")
    docker export "$cid" | tar -C "$rt" -x
    docker rm "$cid" >/dev/null
    chroot "$rt" dpkg --purge python3-pip python3-pip-whl python3-setuptools \
        python3-setuptools-whl python3-wheel python3-venv python3.11-venv >&2
    # nothing is installed into a running container either: drop the package tools (apt,
    # its signature checker and TLS stack, dpkg's per-package file lists; its status file
    # stays for image scanners) and Perl, which only they run, the openssl command, glibc's
    # iconv modules (Python converts text itself), and the parts of Python's library for
    # building and porting code (40 MB in all)
    lib="$rt"/usr/lib/x86_64-linux-gnu
    rm -rf "$rt"/var/cache/* "$rt"/var/log/* \
        "$rt"/usr/bin/apt* "$rt"/usr/lib/apt "$lib"/libapt-* "$rt"/usr/bin/gpgv \
        "$lib"/libgnutls.so* "$lib"/libp11-kit.so* "$lib"/libtasn1.so* "$lib"/libidn2.so* \
        "$lib"/libunistring.so* "$lib"/libhogweed.so* "$lib"/libnettle.so* \
        "$rt"/etc/apt "$rt"/var/lib/apt "$rt"/var/lib/dpkg/info/* "$rt"/usr/bin/openssl \
        "$rt"/usr/bin/perl* "$lib"/perl-base "$rt"/usr/share/perl5 "$lib"/gconv \
        "$rt"/usr/lib/python3.11/lib2to3 "$rt"/usr/lib/python3.11/pydoc_data \
        "$rt"/usr/lib/python3.11/distutils "$rt"/usr/lib/python3.11/test
    # every program and library left still finds the libraries it links, and what the
    # image's final stage and its services need works
    broken=$(chroot "$rt" sh -c 'for f in /usr/bin/* /usr/sbin/* /usr/lib/python3.11/lib-dynload/*.so \
        $(find /usr/lib/x86_64-linux-gnu -name "*.so*" -type f); do
            ldd "$f" 2>/dev/null | grep -q "not found" && echo "$f"; done; true')
    [ -z "$broken" ] || { echo "the trimmed base broke: $broken" >&2; exit 1; }
    chroot "$rt" env LANG=C.UTF-8 python3 -c "import ssl, sqlite3, ctypes, lzma, bz2, zlib, hashlib, decimal, \
uuid, json, multiprocessing, asyncio, locale, encodings.idna; locale.setlocale(locale.LC_ALL, '')"
    chroot "$rt" useradd --help >/dev/null
    tar -C "$rt" -c . | docker import --change "LABEL zencomp.inputs=$twin_inputs" \
        --change 'ENV LANG=C.UTF-8' --change 'CMD ["python3"]' - "$runtime_tag" >&2
fi

# the image installs from wheelhouse/ with no index: this project's wheel (always rebuilt)
# and every dependency's (pip reuses its cache for those)
rm -f wheelhouse/zencomp-*.whl
python3 -m pip wheel --quiet -c constraints.txt -w wheelhouse '.[cluster]' >&2
# the ROS 2 bridge's two, without rosbags' bag-file dependencies (the image drops those parts)
python3 -m pip wheel --quiet --no-deps -c constraints.txt -w wheelhouse rosbags xxhash >&2
previous=$(docker image inspect --format '{{.Id}}' "$image_tag" 2>/dev/null || true)
# --force-rm: a failed step's container goes too, or it would pin its stage against the prune
docker build --force-rm --build-arg BASE_IMAGE="$base_tag" --build-arg RUNTIME_IMAGE="$runtime_tag" \
    -t "$image_tag" . >&2
# the build stage (1.3 GB with the legacy builder) is left untagged: remove it and any
# earlier build's, which carry the stage's label; and the image this one replaced under
# the same tag, unless a container still uses it
docker image prune --force --filter label=zencomp.stage=build >/dev/null
if [ -n "$previous" ] && [ "$previous" != "$(docker image inspect --format '{{.Id}}' "$image_tag")" ]; then
    docker image rm "$previous" >/dev/null 2>&1 || true
fi
echo "$image_tag"
