"""The FMUs' binaries on each platform they ship for, loaded by a second importer written in C
(tests/fmi_host/fmi_host.c): it resolves every FMI 2.0 Co-Simulation function and replays the
recorded inputs. It loads the linux64 .so on this machine and in a Debian 11 tree (an older
glibc), the win64 DLL under wine, and the aarch64-linux .so (64-bit ARM) under qemu. Each must
give the Rust core's reference outputs bit for bit, so that the navigator behaves the same in
any importer as in the robot. The darwin64 library, which nothing here can load, is checked as
macOS's loader reads it.

These tests need what `scripts/cross-tools` installs (zig, a MinGW-w64 compiler, wine, qemu and
the arm64 C library, the Debian 11 tree). Where something is missing they are skipped with the
reason, except under CI (`CI` set), where a missing tool is a failure."""

import csv
import hashlib
import os
import re
import shutil
import struct
import subprocess
import tempfile
import zipfile
from pathlib import Path, PureWindowsPath

import pytest
from fmpy import extract, read_model_description
from fmpy.util import read_csv

from fmuhelp import NAV_FLAGS, NAV_FMU, NAV_INPUTS, NAV_REALS, PASS_FMU, PLANT_FMU, REFERENCE, ROOT, TARGET, N_SONARS, elf_header

HOST_SRC = ROOT / "tests" / "fmi_host" / "fmi_host.c"
WINE_RUN = ROOT / "scripts" / "wine-run"
OLD_ROOT = TARGET / "cross-tools" / "debian11"
ZIG = TARGET / "cross-tools" / "venv" / "bin" / "python-zig"
MINGW = "x86_64-w64-mingw32-gcc"
ARM_SYSROOT = "/usr/aarch64-linux-gnu"
PLANT_OUT = ["x", "y", "theta", "true_x", "true_y", "true_theta"] + [f"sonar[{i}]" for i in range(1, N_SONARS + 1)]


def missing(reason):
    """Skips, or fails under CI, for a tool the win64 tests need."""
    if os.environ.get("CI"):
        pytest.fail(f"{reason}: run scripts/cross-tools")
    pytest.skip(f"{reason}; scripts/cross-tools installs it")


def require_binaries(platform):
    """Skips, or fails under CI, when the FMUs were packaged without `platform`'s binaries."""
    with zipfile.ZipFile(NAV_FMU) as z:
        if not any(n.startswith(f"binaries/{platform}/") for n in z.namelist()):
            missing(f"the FMUs were built without {platform} binaries")


def zig_cc_host(target, exe):
    """Builds the C importer as `exe` with zig for `target`, a zig target with a glibc version."""
    subprocess.run([str(ZIG), "cc", "-target", target, "-std=c99", "-O2", "-Wall", "-Werror",
                    "-o", str(exe), str(HOST_SRC), "-ldl"], check=True)


def has_wine():
    return bool(shutil.which("wine64") or shutil.which("wine") or os.access("/usr/lib/wine/wine64", os.X_OK))


def bits(x):
    return "%016x" % struct.unpack("<Q", struct.pack("<d", float(x)))[0]


def of_bits(h):
    return struct.unpack("<d", struct.pack("<Q", int(h, 16)))[0]


class Host:
    """The C importer built for one platform, with what it takes to run it there: `root` is the
    root directory of the system it runs in (a Debian 11 tree, entered by chroot), if not this
    machine's."""

    def __init__(self, platform, command, env, tmp, root=None):
        self.platform, self.command, self.env, self.tmp, self.root = platform, command, env, tmp, root

    def seen(self, path):
        """`path` as the importer sees it."""
        path = Path(path).resolve()
        return Path("/") / path.relative_to(self.root) if self.root else path

    def library(self, unzipdir, model):
        if self.platform == "win64":
            return str(PureWindowsPath("Z:" + str(Path(unzipdir).resolve())) / "binaries" / "win64" / f"{model}.dll")
        folder = "aarch64-linux" if self.platform == "aarch64-linux" else "linux64"
        return str(self.seen(Path(unzipdir) / "binaries" / folder / f"{model}.so"))

    def uri(self, resources):
        """The resource location as an importer on the platform writes it."""
        if self.platform == "win64":
            return PureWindowsPath("Z:" + str(Path(resources).resolve())).as_uri()
        return self.seen(resources).as_uri()

    def replay(self, fmu, rows, inputs, reals, flags, resources=None):
        """Instantiates the model of `fmu`, sets `inputs` from each row of `rows` before each
        20 ms step, and returns the time, `reals` and `flags` after initialization and after
        each step, decoded from their bits."""
        md = read_model_description(str(fmu))
        vr = {v.name: v.valueReference for v in md.modelVariables}
        unzipdir = extract(str(fmu), unzipdir=str(self.tmp / f"{md.coSimulation.modelIdentifier}-{self.platform}"))
        model = md.coSimulation.modelIdentifier
        vrs = lambda names: ",".join(str(vr[n]) for n in names) or "-"
        args = [self.library(unzipdir, model), md.guid, self.uri(resources or Path(unzipdir) / "resources"),
                "0.02", vrs(inputs), vrs(reals), vrs(flags)]
        stdin = "".join(" ".join(bits(v) for v in row) + "\n" for row in rows)
        p = subprocess.run(self.command + args, input=stdin, capture_output=True, text=True, env=self.env, timeout=300)
        assert p.returncode == 0, f"{self.platform} host failed ({p.returncode}): {p.stderr[-3000:]}"
        out = []
        for line in p.stdout.replace("\r", "").splitlines():
            f = line.split()
            assert len(f) == 1 + len(reals) + len(flags), line
            out.append([of_bits(f[0])] + [of_bits(h) for h in f[1:1 + len(reals)]] + [int(b) for b in f[1 + len(reals):]])
        return out, p.stderr


@pytest.fixture(scope="module", params=["linux64", "linux64-debian11", "win64", "aarch64-linux"])
def host(request, tmp_path_factory):
    if request.param == "linux64-debian11":
        # Debian 11 has glibc 2.31: older than this machine's, as on many a simulation workstation.
        if not (OLD_ROOT / ".complete").is_file():
            missing("no Debian 11 tree")
        if os.geteuid() != 0:
            missing("entering the Debian 11 tree needs root")
        if not ZIG.is_file():
            missing("no zig")
        tmp = Path(tempfile.mkdtemp(prefix="agvnav-test-", dir=OLD_ROOT / "tmp"))
        request.addfinalizer(lambda: shutil.rmtree(tmp, ignore_errors=True))
        exe = tmp / "fmi_host"
        # Linked against glibc 2.17 too, so that it runs there.
        zig_cc_host("x86_64-linux-gnu.2.17", exe)
        host = Host("linux64-debian11", [], dict(os.environ), tmp, root=OLD_ROOT.resolve())
        host.command = ["chroot", str(OLD_ROOT), str(host.seen(exe))]
        return host
    tmp = tmp_path_factory.mktemp(f"host-{request.param}")
    if request.param == "linux64":
        cc = shutil.which("cc") or shutil.which("gcc")
        if not cc:
            missing("no C compiler")
        exe = tmp / "fmi_host"
        subprocess.run([cc, "-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-o", str(exe), str(HOST_SRC), "-ldl"], check=True)
        return Host("linux64", [str(exe)], dict(os.environ), tmp)
    if request.param == "aarch64-linux":
        require_binaries("aarch64-linux")
        if not (ZIG.is_file() and shutil.which("qemu-aarch64") and os.path.isdir(ARM_SYSROOT)):
            missing("no zig, qemu-aarch64 or arm64 C library")
        exe = tmp / "fmi_host"
        zig_cc_host("aarch64-linux-gnu.2.17", exe)
        # The ARM C library for the importer; the FMU's library is opened by its own path.
        return Host("aarch64-linux", ["qemu-aarch64", "-L", ARM_SYSROOT, str(exe)], dict(os.environ), tmp)
    require_binaries("win64")
    if not shutil.which(MINGW):
        missing(f"no {MINGW}")
    if not has_wine():
        missing("no wine")
    exe = tmp / "fmi_host.exe"
    subprocess.run([MINGW, "-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-o", str(exe), str(HOST_SRC)], check=True)
    # The project's wine prefix and the library wine lacks, as for cargo's win64 tests.
    return Host("win64", [str(WINE_RUN), str(exe)], dict(os.environ), tmp)


def recorded(name):
    with open(REFERENCE / name) as f:
        rows = list(csv.reader(f))
    return rows[0], rows[1:]


def test_the_fmus_carry_binaries_for_linux64_win64_and_aarch64_linux():
    """Every FMU, and the SSP's copies, holds a binary per platform, named by its model and
    built for that platform's machine."""
    require_binaries("win64")
    require_binaries("aarch64-linux")
    for fmu in (NAV_FMU, PLANT_FMU, PASS_FMU):
        model = read_model_description(str(fmu)).coSimulation.modelIdentifier
        with zipfile.ZipFile(fmu) as z:
            names = set(z.namelist())
            so, dll, arm = (f"binaries/linux64/{model}.so", f"binaries/win64/{model}.dll",
                            f"binaries/aarch64-linux/{model}.so")
            assert {so, dll, arm} <= names, fmu
            # 64-bit ELF for x86-64 and for AArch64.
            assert elf_header(z.read(so)) == (2, 62) and elf_header(z.read(arm)) == (2, 183)
            dll = z.read(dll)
        # A PE image for x86-64: "MZ", then at e_lfanew "PE\0\0" and machine 0x8664.
        pe = struct.unpack_from("<I", dll, 0x3C)[0]
        assert dll[:2] == b"MZ" and dll[pe:pe + 4] == b"PE\0\0" and struct.unpack_from("<H", dll, pe + 4)[0] == 0x8664


def glibc_versions(library):
    """The glibc symbol versions a shared library needs, from its dynamic symbol table."""
    out = subprocess.run(["objdump", "-T", str(library)], check=True, capture_output=True, text=True).stdout
    return {tuple(int(p) for p in v.split(".")) for v in re.findall(r"\(GLIBC_([0-9.]+)\)", out)}


@pytest.mark.parametrize("platform", ["linux64", "aarch64-linux"])
def test_the_linux_binaries_load_on_glibc_2_17_and_later(tmp_path, platform):
    """Linked against glibc 2.17 (by cargo-zigbuild), not this machine's: a library built here
    needs glibc 2.34 and fails to load on Debian 11, Ubuntu 20.04 or RHEL 8."""
    if not shutil.which("objdump"):
        missing("no objdump")
    if platform == "aarch64-linux":
        require_binaries(platform)
    for fmu in (NAV_FMU, PLANT_FMU, PASS_FMU):
        model = read_model_description(str(fmu)).coSimulation.modelIdentifier
        with zipfile.ZipFile(fmu) as z:
            lib = tmp_path / f"{model}.so"
            lib.write_bytes(z.read(f"binaries/{platform}/{model}.so"))
        versions = glibc_versions(lib)
        assert versions, "a library that uses glibc names its versions"
        if max(versions) > (2, 17) and not os.environ.get("CI"):
            pytest.skip(f"{model}.so was linked against this machine's glibc (no cargo-zigbuild); scripts/cross-tools installs it")
        assert max(versions) <= (2, 17), f"{platform} {model}.so needs glibc {'.'.join(map(str, max(versions)))}"


def macho_slices(lib):
    """The (CPU type, bytes) of each architecture in a universal Mach-O file."""
    assert struct.unpack_from(">I", lib, 0)[0] == 0xCAFEBABE, "a universal binary"
    n = struct.unpack_from(">I", lib, 4)[0]
    return [(cpu, lib[off:off + size])
            for cpu, _, off, size, _ in (struct.unpack_from(">iiIII", lib, 8 + 20 * i) for i in range(n))]


def macho_commands(image):
    """The load commands of a 64-bit Mach-O image: (command, its bytes)."""
    magic, _, _, filetype, ncmds = struct.unpack_from("<IiiII", image, 0)
    assert magic == 0xFEEDFACF and filetype == 6, "a 64-bit dynamic library"
    out, at = [], 32
    for _ in range(ncmds):
        cmd, size = struct.unpack_from("<II", image, at)
        out.append((cmd, image[at:at + size]))
        at += size
    return out


def cstr(b, at):
    return b[at:b.index(b"\0", at)].decode()


def uleb(b, at):
    value, shift = 0, 0
    while True:
        byte = b[at]
        at += 1
        value |= (byte & 0x7F) << shift
        shift += 7
        if byte < 0x80:
            return value, at


def export_trie_names(trie):
    """The names that dyld finds in a Mach-O export trie (what dlsym looks up)."""
    names, todo = [], [(0, "")]
    while todo:
        node, prefix = todo.pop()
        size, at = uleb(trie, node)
        if size:
            names.append(prefix)
        at += size
        children = trie[at]
        at += 1
        for _ in range(children):
            edge = cstr(trie, at)
            child, at = uleb(trie, at + len(edge.encode()) + 1)
            todo.append((child, prefix + edge))
    return names


def test_the_darwin64_binaries_are_universal_signed_and_export_every_fmi_function(tmp_path):
    """There is no Mac here to load them, so their make-up is checked as macOS's loader reads it:
    an Intel and an Apple silicon image, each a library for macOS 11 or later that needs only the
    system library, exports every FMI function the linux64 library does and has unwind tables;
    the Apple silicon image signed (ad hoc, as the linker signs), its page hashes matching its
    bytes."""
    require_binaries("darwin64")
    if not shutil.which("objdump"):
        missing("no objdump")
    for fmu in (NAV_FMU, PLANT_FMU, PASS_FMU):
        model = read_model_description(str(fmu)).coSimulation.modelIdentifier
        with zipfile.ZipFile(fmu) as z:
            (tmp_path / "lib.so").write_bytes(z.read(f"binaries/linux64/{model}.so"))
            dylib = z.read(f"binaries/darwin64/{model}.dylib")
        dump = subprocess.run(["objdump", "-T", str(tmp_path / "lib.so")], check=True, capture_output=True, text=True).stdout
        fmi = {line.split()[-1] for line in dump.splitlines() if " .text" in line and line.split()[-1].startswith("fmi2")}
        assert len(fmi) == 34, sorted(fmi)
        slices = dict(macho_slices(dylib))
        assert set(slices) == {0x01000007, 0x0100000C}, "x86_64 and arm64"
        for cpu, image in slices.items():
            cmds = macho_commands(image)
            by = lambda c: [body for cmd, body in cmds if cmd == c]
            # LC_ID_DYLIB: a name of the library's own, not a path of the machine that built it.
            assert [cstr(b, struct.unpack_from("<I", b, 8)[0]) for b in by(0xD)] == ["@rpath/agvfmu.dylib"]
            # LC_BUILD_VERSION: macOS (platform 1), 11.0 or older as the minimum.
            (build,) = by(0x32)
            platform_, minos = struct.unpack_from("<II", build, 8)
            assert platform_ == 1 and (minos >> 16, (minos >> 8) & 0xFF) <= (11, 0), hex(minos)
            # LC_LOAD_DYLIB: only the system library, which every Mac has.
            assert [cstr(b, struct.unpack_from("<I", b, 8)[0]) for b in by(0xC)] == ["/usr/lib/libSystem.B.dylib"]
            # LC_DYLD_INFO_ONLY's export trie, or LC_DYLD_EXPORTS_TRIE.
            tries = [image[o:o + n] for o, n in (struct.unpack_from("<II", b, 40) for b in by(0x80000022))]
            tries += [image[o:o + n] for o, n in (struct.unpack_from("<II", b, 8) for b in by(0x80000033))]
            exported = {n[1:] for t in tries for n in export_trie_names(t) if n.startswith("_fmi2")}
            assert exported == fmi, f"{model} {hex(cpu)}: {sorted(fmi ^ exported)}"
            # LC_SEGMENT_64 __TEXT: the unwind tables and landing pads that let the FFI shell
            # catch a panic instead of aborting the importer.
            text = [b for b in by(0x19) if b[8:24].rstrip(b"\0") == b"__TEXT"][0]
            sections = {text[72 + 80 * k:88 + 80 * k].rstrip(b"\0").decode(): struct.unpack_from("<Q", text, 72 + 80 * k + 40)[0]
                        for k in range(struct.unpack_from("<I", text, 64)[0])}
            assert all(sections.get(n, 0) > 0 for n in ("__unwind_info", "__eh_frame", "__gcc_except_tab")), sections
            signatures = by(0x1D)
            if cpu != 0x0100000C:
                continue
            # LC_CODE_SIGNATURE: Apple silicon loads signed code only. A SuperBlob holding a
            # CodeDirectory whose SHA-256 page hashes are those of the image up to its code limit.
            (sig,) = signatures
            off, size = struct.unpack_from("<II", sig, 8)
            blob = image[off:off + size]
            magic, _, count = struct.unpack_from(">III", blob, 0)
            assert magic == 0xFADE0CC0
            (cd_at,) = [at for typ, at in (struct.unpack_from(">II", blob, 12 + 8 * i) for i in range(count)) if typ == 0]
            cd = blob[cd_at:]
            (cd_magic, _, _, _, hash_at, _, _, pages, limit, hash_size, hash_type, _, page_shift) = \
                struct.unpack_from(">IIIIIIIIIBBBB", cd, 0)
            assert cd_magic == 0xFADE0C02 and hash_type == 2 and hash_size == 32
            page = 1 << page_shift
            assert pages == (limit + page - 1) // page and limit == off
            for k in range(pages):
                want = cd[hash_at + 32 * k:hash_at + 32 * (k + 1)]
                assert hashlib.sha256(image[k * page:min((k + 1) * page, limit)]).digest() == want, f"page {k}"


def test_the_navigator_replays_the_core_bit_for_bit(host):
    header, rows = recorded("agvnav_in.csv")
    assert header[1:] == NAV_INPUTS
    ref = read_csv(str(REFERENCE / "agvnav_ref.csv"))
    # The reference steps on every input row but the last, at the stop time.
    out, _ = host.replay(NAV_FMU, [r[1:] for r in rows[:len(ref)]], NAV_INPUTS, NAV_REALS, NAV_FLAGS)
    # Row 0 is the state after initialization; row k + 1 that after the step on input row k.
    assert len(out) == len(ref) + 1
    for k, got in enumerate(out[1:]):
        want = [ref["time"][k]] + [ref[n][k] for n in NAV_REALS] + [int(ref[n][k]) for n in NAV_FLAGS]
        assert got == want, f"{host.platform}, step {k}: {got} against {want}"
    assert max(abs(r[1]) for r in out) > 0.1, "the run drives"


def test_the_plant_replays_the_core_bit_for_bit(host):
    ref = read_csv(str(REFERENCE / "agvplant_ref.csv"))
    # The reference drives at 0.3 and 0.25 m/s for 5 s.
    out, _ = host.replay(PLANT_FMU, [[0.3, 0.25]] * (len(ref) - 1), ["wheel_speed_left", "wheel_speed_right"],
                         PLANT_OUT, ["collided"])
    assert len(out) == len(ref)
    for k, got in enumerate(out):
        want = [ref["time"][k]] + [ref[n][k] for n in PLANT_OUT] + [int(ref["collided"][k])]
        assert got == want, f"{host.platform}, row {k}: {got} against {want}"


def test_the_configuration_is_read_from_a_resource_path_that_needs_escapes(host):
    """An edited configuration in a folder named with a space and a non-ASCII letter is the one
    the instance starts from, through the URI the platform's importers write."""
    unzipdir = extract(str(NAV_FMU), unzipdir=str(host.tmp / "edited"))
    res = host.tmp / "my resources é"
    shutil.copytree(Path(unzipdir) / "resources", res)
    cfg = (res / "config.toml").read_text()
    assert "wheel_base = 0.4\n" in cfg
    (res / "config.toml").write_text(cfg.replace("wheel_base = 0.4\n", "wheel_base = 0.45\n"))
    out, log = host.replay(NAV_FMU, [], [], ["wheel_base"], [], resources=res)
    assert out == [[0.0, 0.45]], log
    # And a location that names no folder is said, not passed over.
    out, log = host.replay(NAV_FMU, [], [], ["wheel_base"], [], resources=host.tmp / "no such folder")
    assert out == [[0.0, 0.4]]
    assert "names no directory" in log, log
