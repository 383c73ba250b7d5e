"""Tests for facemodes.fem.calculix (deck writer, parsers, and ccx runs)."""

import math
import re
import shutil

import numpy as np
import pytest

from facemodes.fem import calculix as cx, shell_model

HAVE_CCX = shutil.which("ccx") is not None
needs_ccx = pytest.mark.skipif(
    not HAVE_CCX, reason="CalculiX 'ccx' not on PATH (apt-get install calculix-ccx)")

E, NU, RHO = (getattr(shell_model.Material(), k) for k in ("E_mpa", "nu", "rho_t_per_mm3"))  # the default


def plate_mesh(n, a=100.0):
    """Square a x a mm plate in z=0, n x n cells, each split into two right
    triangles along the same diagonal.  Returns vertices, faces, border."""
    x = np.linspace(0.0, a, n + 1)
    xx, yy = np.meshgrid(x, x, indexing="xy")
    v = np.column_stack([xx.ravel(), yy.ravel(), np.zeros(xx.size)])

    def vid(i, j):
        return j * (n + 1) + i

    f = []
    for j in range(n):
        for i in range(n):
            c0, c1, c2, c3 = vid(i, j), vid(i + 1, j), vid(i + 1, j + 1), vid(i, j + 1)
            f += [(c0, c1, c2), (c0, c2, c3)]
    on_border = (np.isclose(v[:, 0], 0) | np.isclose(v[:, 0], a)
                 | np.isclose(v[:, 1], 0) | np.isclose(v[:, 1], a))
    return v, np.array(f), np.flatnonzero(on_border)


def leissa_hz(lam2, a=100.0, h=1.0):
    """Frequency (Hz) from lambda^2 = omega a^2 sqrt(rho h / D)."""
    d = E * h**3 / (12.0 * (1.0 - NU**2))
    return lam2 / a**2 * math.sqrt(d / (RHO * h)) / (2.0 * math.pi)


def read_blocks(text):
    """Deck text -> list of (keyword line, [data lines]), comments dropped."""
    blocks = []
    for line in text.splitlines():
        if line.startswith("**") or not line.strip():
            continue
        if line.startswith("*"):
            blocks.append((line, []))
        else:
            blocks[-1][1].append(line)
    return blocks


def block_rows(blocks, keyword):
    """Data rows (split on commas) of every block whose keyword is exactly
    ``keyword`` (e.g. "*NODE" matches "*NODE, NSET=X", not "*NODE FILE")."""
    rows = []
    for key, data in blocks:
        if key.split(",")[0].strip().upper() == keyword:
            rows += [[s.strip() for s in d.split(",") if s.strip()] for d in data]
    return rows


# ---------------------------------------------------------------- deck


@pytest.fixture
def tiny():
    v, f, border = plate_mesh(2, a=10.0)  # 9 vertices, 8 faces, 8 border
    t = np.where(np.arange(len(f)) < 4, 1.0, 2.5)  # two thickness regions
    return v, f, t, border


def test_deck_counts_sections_and_midside_nodes(tmp_path, tiny):
    v, f, t, border = tiny
    info = cx.write_deck(tmp_path / "d.inp", v, f, t, border)
    blocks = read_blocks((tmp_path / "d.inp").read_text())

    edges = {frozenset(e) for tri in f.tolist()
             for e in ((tri[0], tri[1]), (tri[1], tri[2]), (tri[2], tri[0]))}
    nodes = {int(r[0]): np.array(r[1:], float) for r in block_rows(blocks, "*NODE")}
    elems = [list(map(int, r)) for r in block_rows(blocks, "*ELEMENT")]

    assert info["element"] == "S6"
    assert len(nodes) == info["n_nodes"] == len(v) + len(edges)
    assert sorted(nodes) == list(range(1, len(v) + len(edges) + 1))
    assert len(elems) == info["n_elements"] == len(f)
    assert all(len(e) == 7 for e in elems)  # number + 6 nodes
    np.testing.assert_array_equal([e[1:4] for e in elems], f + 1)
    for i in range(len(v)):  # corners keep input order and coordinates
        np.testing.assert_allclose(nodes[i + 1], v[i])

    # One midside node per unique edge, shared by both faces of the edge,
    # at the edge's midpoint.
    mid_of_edge = {}
    for e in elems:
        c = e[1:4]
        for (p, q), mid in zip(((c[0], c[1]), (c[1], c[2]), (c[2], c[0])), e[4:7]):
            key = frozenset((p, q))
            assert mid_of_edge.setdefault(key, mid) == mid
            np.testing.assert_allclose(nodes[mid], 0.5 * (nodes[p] + nodes[q]))
    assert len(mid_of_edge) == len(edges)
    assert len(set(mid_of_edge.values())) == len(edges)
    assert min(mid_of_edge.values()) == len(v) + 1

    # One *SHELL SECTION per thickness, each on an ELSET holding exactly
    # that thickness's faces.
    sections = [(k, d) for k, d in blocks if k.upper().startswith("*SHELL SECTION")]
    assert len(sections) == len(np.unique(t)) == 2
    elsets = {}
    for k, d in blocks:
        if k.upper().startswith("*ELSET"):
            name = k.split("ELSET=")[1].split(",")[0].strip()
            elsets[name] = [int(s) for line in d for s in line.split(",") if s.strip()]
    for k, d in sections:
        name = k.split("ELSET=")[1].split(",")[0].strip()
        thick = float(d[0].split(",")[0])
        assert sorted(elsets[name]) == sorted((np.flatnonzero(t == thick) + 1).tolist())

    keys = [k.upper() for k, _ in blocks]
    assert "*FREQUENCY" in keys and "*NODE FILE, OUTPUT=2D" in keys
    assert block_rows(blocks, "*FREQUENCY") == [["20"]]
    assert block_rows(blocks, "*NODE FILE") == [["U"]]
    assert any(k.startswith("*MATERIAL") for k in keys)
    assert [[float(x) for x in row] for row in block_rows(blocks, "*ELASTIC")] == [[E, NU]]
    assert [[float(x) for x in row] for row in block_rows(blocks, "*DENSITY")] == [[RHO]]


def test_deck_boundary_sets(tmp_path, tiny):
    v, f, t, border = tiny
    n = len(v)
    cx.write_deck(tmp_path / "c.inp", v, f, t, border, boundary="clamped")
    blocks = read_blocks((tmp_path / "c.inp").read_text())
    assert block_rows(blocks, "*BOUNDARY") == [["NFIXED", "1", "6"]]
    fixed = {int(s) for r in block_rows(blocks, "*NSET") for s in r}
    elems = [list(map(int, r)) for r in block_rows(blocks, "*ELEMENT")]

    # Expected: border corners + midside nodes of edges used by one face
    # whose both ends are fixed.  Interior diagonals joining two border
    # nodes (they exist in this mesh) must stay free.
    uses = {}
    for e in elems:
        c = e[1:4]
        for (p, q), mid in zip(((c[0], c[1]), (c[1], c[2]), (c[2], c[0])), e[4:7]):
            uses.setdefault(mid, [p, q, 0])[2] += 1
    border1 = set((border + 1).tolist())
    want_mid = {m for m, (p, q, k) in uses.items() if k == 1 and {p, q} <= border1}
    interior_diag = {m for m, (p, q, k) in uses.items() if k == 2 and {p, q} <= border1}
    assert interior_diag, "mesh should contain an interior edge between border nodes"
    assert fixed == border1 | want_mid
    assert not fixed & interior_diag
    assert all(m > n for m in want_mid)

    cx.write_deck(tmp_path / "p.inp", v, f, t, border, boundary="pinned")
    assert block_rows(read_blocks((tmp_path / "p.inp").read_text()),
                      "*BOUNDARY") == [["NFIXED", "1", "3"]]
    info = cx.write_deck(tmp_path / "fr.inp", v, f, t, border, boundary="free")
    assert "*BOUNDARY" not in (tmp_path / "fr.inp").read_text()
    assert info["n_fixed_nodes"] == 0

    with pytest.raises(ValueError):
        cx.write_deck(tmp_path / "x.inp", v, f, t, border, boundary="glued")


def test_deck_s3_has_no_midside_nodes(tmp_path, tiny):
    v, f, t, border = tiny
    info = cx.write_deck(tmp_path / "s3.inp", v, f, t, border, element="S3")
    blocks = read_blocks((tmp_path / "s3.inp").read_text())
    assert info["n_nodes"] == len(block_rows(blocks, "*NODE")) == len(v)
    assert info["n_midside_nodes"] == 0
    assert any("TYPE=S3" in k for k, _ in blocks)
    assert all(len(r) == 4 for r in block_rows(blocks, "*ELEMENT"))


def test_deck_is_deterministic_and_atomic(tmp_path, tiny):
    v, f, t, border = tiny
    cx.write_deck(tmp_path / "a.inp", v, f, t, border)
    # Same mesh through other container types -> same bytes.
    cx.write_deck(tmp_path / "b.inp", v.tolist(), f.tolist(), list(t), list(border[::-1]))
    a, b = (tmp_path / "a.inp").read_bytes(), (tmp_path / "b.inp").read_bytes()
    assert a == b
    assert a.startswith(b"** CalculiX deck written by facemodes")
    cx.write_deck(tmp_path / "a.inp", v, f, t, border)  # overwrite in place
    assert (tmp_path / "a.inp").read_bytes() == a
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.inp", "b.inp"]


def test_deck_rejects_bad_input(tmp_path, tiny):
    v, f, t, border = tiny
    with pytest.raises(ValueError):
        cx.write_deck(tmp_path / "x.inp", v, f, t[:-1], border)
    with pytest.raises(ValueError):
        cx.write_deck(tmp_path / "x.inp", v, f, -t, border)
    with pytest.raises(ValueError):
        cx.write_deck(tmp_path / "x.inp", np.vstack([v, [[99.0, 0, 0]]]), f, t, border)
    with pytest.raises(ValueError):
        cx.write_deck(tmp_path / "x.inp", v, f, t, border, element="S8")


# ---------------------------------------------------------------- parsers


def _frd_float(x):
    return f"{x:12.5E}"


def synthetic_frd(modes, n_total, freqs):
    """An .frd text in ccx 2.20's ascii layout: node block, element block,
    then per mode a DISP block (and a STRESS block to be skipped)."""
    out = ["    1C", "    1UUSER", f"    2C{n_total:30d}{1:37d}"]
    out += [f" -1{i:10d}" + "".join(_frd_float(c) for c in (i, 0.0, 0.0))
            for i in range(1, n_total + 1)]
    out += [" -3", f"    3C{1:30d}{1:37d}", f" -1{1:10d}    8    0    1",
            " -2" + "".join(f"{i:10d}" for i in range(1, 7)), " -3"]
    for k, (u, fr) in enumerate(zip(modes, freqs), start=1):
        out += [f"    1PSTEP{k:25d}{1:12d}{1:12d}",
                f"  100CL  {100 + k} {fr:11.7f}{n_total:12d}{2:22d}{k:5d}MODAL      1",
                " -4  DISP        4    1",
                " -5  D1          1    2    1    0",
                " -5  D2          1    2    2    0",
                " -5  D3          1    2    3    0",
                " -5  ALL         1    2    0    0    1ALL"]
        # Nodes deliberately out of order: the parser must go by number.
        for i in list(range(n_total, 0, -1)):
            out.append(f" -1{i:10d}" + "".join(_frd_float(c) for c in u[i - 1]))
        out += [" -3", f"  100CL  {200 + k} {fr:11.7f}{n_total:12d}",
                " -4  STRESS      6    1"]
        out += [f" -1{i:10d}" + _frd_float(9.9) * 6 for i in range(1, n_total + 1)]
        out.append(" -3")
    out.append(" 9999")
    return "\n".join(out) + "\n"


def test_parse_frd_fields_that_run_together(tmp_path):
    rng = np.random.default_rng(0)
    n_total, n_corner = 7, 4
    # Negative values with large exponents make fields touch: "-1.2E+01-3.4E-05".
    modes = [-(10.0 ** rng.uniform(-5, 3, size=(n_total, 3))) for _ in range(2)]
    modes[1][:, 1] *= -1  # mix signs
    text = synthetic_frd(modes, n_total, [123.4, 567.8])
    assert any(re.search(r"\d-\d\.", ln[13:]) for ln in text.splitlines()
               if ln.startswith(" -1"))
    path = tmp_path / "s.frd"
    path.write_text(text)
    got = cx.parse_frd_displacements(path, n_corner)
    assert got.shape == (2, n_corner, 3)
    want = np.stack([m[:n_corner] for m in modes])
    np.testing.assert_allclose(got, want, rtol=1e-5)

    with pytest.raises(cx.CalculixError):
        cx.parse_frd_displacements(path, n_total + 1)  # node 8 missing


DAT_TEMPLATE = """
     E I G E N V A L U E   O U T P U T

 MODE NO    EIGENVALUE                       FREQUENCY
                                     REAL PART            IMAGINARY PART
                           (RAD/TIME)      (CYCLES/TIME     (RAD/TIME)

{rows}

     P A R T I C I P A T I O N   F A C T O R S

MODE NO.   X-COMPONENT     Y-COMPONENT     Z-COMPONENT     X-ROTATION      Y-ROTATION      Z-ROTATION

      1   0.2602932E-16   0.6793543E-17   0.6138584E-02   0.3069292E+00  -0.3069292E+00  -0.7451776E-15
      2   0.9733778E-17   0.1941852E-16  -0.4712389E-12  -0.9836820E-01  -0.9836820E-01   0.5691483E-15
"""


def test_parse_dat_frequencies(tmp_path):
    hz = np.array([0.0, 935.7977933, 1916.199321, 1953.112317])
    rows = []
    for k, f in enumerate(hz, start=1):
        w = 2 * math.pi * f
        lam = w * w if f > 0 else -2.05e-3  # a rigid mode: eigenvalue < 0
        rows.append(f"{k:7d}   {lam:.7E}   {w:.7E}   {f:.7E}   {0.0:.7E}")
    path = tmp_path / "m.dat"
    path.write_text(DAT_TEMPLATE.format(rows="\n".join(rows)))
    got = cx.parse_dat_frequencies(path)
    np.testing.assert_allclose(got, hz, rtol=1e-7)
    assert np.all(np.diff(got) >= 0)

    (tmp_path / "empty.dat").write_text("\n nothing here\n")
    with pytest.raises(cx.CalculixError):
        cx.parse_dat_frequencies(tmp_path / "empty.dat")


def test_missing_ccx_is_reported(tmp_path, tiny):
    v, f, t, border = tiny
    deck = tmp_path / "d.inp"
    cx.write_deck(deck, v, f, t, border)
    name = "ccx-does-not-exist-here"
    assert cx.ccx_version(name) is None
    with pytest.raises(cx.CalculixError, match="not found") as err:
        cx.run_ccx(deck, ccx=name)
    assert str(deck) in str(err.value)


# ---------------------------------------------------------------- with ccx


@needs_ccx
def test_ccx_version():
    v = cx.ccx_version()
    assert v is not None and v[0].isdigit()


@needs_ccx
def test_run_ccx_error_quotes_output(tmp_path):
    deck = tmp_path / "bad.inp"
    # Shell without a section: ccx stops with an *ERROR.
    deck.write_text("*NODE\n1,0,0,0\n2,1,0,0\n3,0,1,0\n"
                    "*ELEMENT, TYPE=S3, ELSET=E\n1,1,2,3\n"
                    "*STEP\n*FREQUENCY\n2\n*END STEP\n")
    with pytest.raises(cx.CalculixError) as err:
        cx.run_ccx(deck, threads=1, timeout_s=60)
    msg = str(err.value)
    assert str(deck) in msg and "ERROR" in msg


@pytest.fixture(scope="module")
def clamped_plate():
    # 20 x 20 cells: S6's first clamped-plate frequency is ~1.4 % high here
    # (~4 % at 12 x 12); one ccx run of about a second.
    v, f, border = plate_mesh(20)
    res = cx.solve(v, f, np.full(len(f), 1.0), border, boundary="clamped",
                   n_modes=6, element="S6", threads=1, timeout_s=300)
    return v, f, border, res


@needs_ccx
def test_clamped_plate_matches_leissa(clamped_plate):
    v, f, border, res = clamped_plate
    fr = res["frequency_hz"]
    assert fr.shape == (6,)
    assert np.all(np.diff(fr) >= 0) and fr[0] > 0
    assert abs(fr[0] / leissa_hz(35.99) - 1) < 0.02
    # The (1,2)/(2,1) pair: looser, the one-way diagonals split it a little.
    np.testing.assert_allclose(fr[1:3], leissa_hz(73.41), rtol=0.03)
    assert res["solver_version"].startswith("CalculiX")
    assert res["wall_time_s"] > 0
    assert res["deck"] is None  # temporary folder removed (keep=False)


@needs_ccx
def test_clamped_plate_shapes(clamped_plate):
    v, f, border, res = clamped_plate
    s = res["shapes"]
    assert s.shape == (6, len(v), 3)
    assert np.all(np.isfinite(s))
    assert np.max(np.abs(s[:, border])) == 0.0
    inner = np.setdiff1d(np.arange(len(v)), border)
    # Bending modes: out-of-plane motion dominates, every mode moves.
    assert np.all(np.max(np.abs(s[:, inner, 2]), axis=1) > 0)
    assert np.max(np.abs(s[:, :, :2])) < 1e-6 * np.max(np.abs(s[:, :, 2]))
    # First mode has no nodal line: one sign over the interior.
    w1 = s[0, inner, 2]
    assert np.all(w1 > 0) or np.all(w1 < 0)
    # Mass-normalised (phi^T M phi = 1): for a uniform plate with lumped
    # mass rho h dA, sum(w^2) * rho h dA is ~1 (mesh-level accuracy).
    da = (100.0 / 20) ** 2
    assert 0.8 < np.sum(s[0, :, 2] ** 2) * RHO * 1.0 * da < 1.2


@needs_ccx
def test_pinned_plate_is_simply_supported(tmp_path):
    # Translations-only on an expanded shell edge act as a hinge at the
    # mid-surface: the simply supported value lambda^2 = 2 pi^2.
    v, f, border = plate_mesh(12)
    res = cx.solve(v, f, 1.0, border, boundary="pinned", n_modes=2,
                   threads=1, workdir=tmp_path, timeout_s=300)
    assert abs(res["frequency_hz"][0] / leissa_hz(2 * math.pi**2) - 1) < 0.02
    assert (tmp_path / "facemodes.inp").is_file()
    assert res["deck"] == str(tmp_path / "facemodes.inp")


def test_deck_fields_fit_ccx_20_character_limit(tmp_path):
    """ccx refuses fields longer than 20 characters ("*ERROR reading *NODE"); coordinates like -5.72e-14 and 1/3
    must still fit."""
    v = np.array([[0.0, 0.0, -5.720231550808323e-14], [1.0 / 3.0, 0.0, 0.0], [0.0, 2.0 / 3.0, -0.1234567890123456]])
    f = np.array([[0, 1, 2]])
    path = tmp_path / "deck.inp"
    cx.write_deck(path, v, f, 1.0, [0, 1, 2])
    for line in path.read_text().splitlines():
        if line and not line.startswith("*"):
            assert all(len(field.strip()) <= 20 for field in line.split(",")), line


@needs_ccx
def test_ccx_and_scipy_agree_on_a_plate_with_a_stiffness_region():
    # A soft disc (E x 0.2) in one corner of a clamped plate, blended over 30 mm: the modes gather there. S6 is
    # the element that agrees with the scipy shell (S3 is 50-115 % too stiff in bending).
    from facemodes.fem import modal_basis as fem

    v, f, border = plate_mesh(20)
    soft = shell_model.stiffness_by_region(v, f, [{"stiffness_factor": 0.2, "radius_mm": 35.0, "transition_mm": 30.0,
                                           "center": [25.0, 25.0, 0.0]}])
    assert 0.2 == soft.min() and soft.max() == 1.0 and len(np.unique(soft)) > 10
    ours = fem.modal_basis(v, f, 1.0, n_modes=6, border=border, stiffness_factor=soft)
    uniform = fem.modal_basis(v, f, 1.0, n_modes=6, border=border)
    ccx = fem.calculix_modal_basis(v, f, np.full(len(f), 1.0), 6, "clamped", shell_model.Material(), "lumped", border,
                                   element="S6", threads=1, stiffness_factor=soft)
    ccx_uniform = fem.calculix_modal_basis(v, f, np.full(len(f), 1.0), 6, "clamped", shell_model.Material(), "lumped",
                                           border, element="S6", threads=1)
    assert ccx.provenance["stiffness_factor_min"] == 0.2
    # The two elements differ by 1-3 % on this mesh, with or without the region; what the region does to the
    # frequencies (soft over uniform) they agree on within 1 %.
    error = ccx.frequency_hz / ours.frequency_hz - 1
    assert np.abs(error).max() < 0.04, error
    effect = (ccx.frequency_hz / ccx_uniform.frequency_hz) / (ours.frequency_hz / uniform.frequency_hz) - 1
    assert np.abs(effect).max() < 0.01, effect
    # The region matters far beyond those tolerances: the soft plate's first mode is well below the uniform one's.
    assert ours.frequency_hz[0] < 0.8 * uniform.frequency_hz[0]
    A, B = ours.shapes[0].ravel(), ccx.shapes[0].ravel()
    M = ours.mass_translational
    assert (A @ M @ B) ** 2 / ((A @ M @ A) * (B @ M @ B)) > 0.95


@pytest.fixture(scope="module")
def face_surface():
    """A real-face phantom actor's FE surface (the kit's topology, repaired to about 1,000 nodes), mm."""
    from facemodes.capture import ict_face
    from facemodes.surface import facekit

    v, f = ict_face.actor_mesh(0, 1)
    fixed = facekit.fe_surface(v, f, target_nodes=1000, name="actor1")
    return fixed.vertices, fixed.faces


@pytest.mark.slow  # about 15 s: a 50 mm shell expanded and checked, then solved by scipy
@needs_ccx
def test_a_thick_shell_that_ccx_would_fold_is_refused_up_front_and_auto_takes_scipy(tmp_path, face_surface):
    from facemodes import config as cfg
    from facemodes.fem import modal_basis as fem

    v, f = face_surface
    default = cfg.validate({"modes": {"n_modes": 10}})  # the package's model: 50 mm, 25 mm about the mouth
    thickness = shell_model.ShellModel.from_config(v, f, default).thickness
    assert thickness.max() == 50.0
    folded = cx.folded_elements(v, f, thickness)
    assert 0 < len(folded) < len(f)
    # ccx's own check is what a solve meets: the S6 deck of that model stops ccx on those elements.
    cx.write_deck(tmp_path / "s6.inp", v, f, thickness, [], boundary="free", n_modes=5, element="S6")
    with pytest.raises(cx.CalculixError, match="nonpositive jacobian"):
        cx.run_ccx(tmp_path / "s6.inp")
    # Asked for by name, S6 is refused before anything is written; the message is one line.
    s6 = cfg.validate({"modes": {"n_modes": 10, "calculix_element": "S6"}})
    with pytest.raises(cx.CalculixError, match=rf"folds on {len(folded)} of {len(f)} elements") as refused:
        fem.write_calculix_deck(tmp_path / "refused.inp", v, f, s6)
    assert "\n" not in str(refused.value) and not (tmp_path / "refused.inp").exists()
    # A calculix solve of it is refused too (US3 would be another model), before ccx solves anything.
    with pytest.raises(cx.CalculixError, match="modes.solver calculix: .*US3 is another model"):
        fem.build_modal_basis(v, f, cfg.validate({"modes": {"n_modes": 10, "solver": "calculix"}}))
    # auto never picks the route that fails: scipy, and it says why.
    auto = fem.build_modal_basis(v, f, cfg.validate({"modes": {"n_modes": 10, "solver": "auto"}}))
    assert auto.provenance["solver"] == "scipy" and "folds on" in auto.provenance["solver_choice"]
    scipy = fem.build_modal_basis(v, f, default)
    assert np.allclose(auto.frequency_hz, scipy.frequency_hz)
    # The deck (auto element) is ccx's unexpanded US3, which ccx solves, its header saying why.
    info = fem.write_calculix_deck(tmp_path / "us3.inp", v, f, default)
    assert info["element"] == "US3" and "folds on" in info["element_reason"]
    assert "** element US3: a 50 mm shell" in (tmp_path / "us3.inp").read_text()
    cx.run_ccx(tmp_path / "us3.inp")
    frequency = cx.parse_dat_frequencies(tmp_path / "us3.dat")
    assert len(frequency) == 10 and np.all(frequency > 0)
    # ... but a Mindlin plate 50 mm thick is another model: its frequencies come out well below the Kirchhoff
    # shell's (bench/calculix.py prints how far), which is why a solve does not take it silently.
    assert frequency[0] < 0.9 * scipy.frequency_hz[0]


@needs_ccx
def test_a_thin_shell_on_a_face_is_solved_by_ccx_s6_as_by_scipy(face_surface):
    from facemodes import config as cfg
    from facemodes.fem import modal_basis as fem

    v, f = face_surface
    thin = {"modes": {"n_modes": 10}, "thickness": {"default_mm": 3.0, "regions": []}}
    assert len(cx.folded_elements(v, f, 3.0)) == 0
    ccx = fem.build_modal_basis(v, f, cfg.validate(thin | {"modes": {"n_modes": 10, "solver": "auto"}}))
    assert ccx.provenance["solver"] == "calculix" and "S6" in ccx.provenance["element"]
    scipy = fem.build_modal_basis(v, f, cfg.validate(thin))
    # The same model: on this coarse curved mesh the elements differ by a few per cent (S6's expansion follows the
    # curvature, the flat facets do not; bench/calculix.py prints the figures on finer meshes).
    error = ccx.frequency_hz / scipy.frequency_hz - 1
    assert np.abs(error).max() < 0.08, error


@needs_ccx
@pytest.mark.slow
def test_the_workflows_default_model_of_a_measured_face_goes_to_ccx_only_where_ccx_solves_it(tmp_path, measured):
    """The measured neutral (stereo chain), its FE surface by the repair stage, the workflow's configuration: the
    deck the workflow writes is one ccx solves, and no solve takes a ccx route that fails."""
    from pathlib import Path

    from facemodes import config as cfg
    from facemodes.fem import modal_basis as fem
    from facemodes.io.neutral import neutral_mesh
    from facemodes.surface import repair

    surface = repair.repair(*neutral_mesh(measured.rec), target_nodes=1500)
    v, f = surface.vertices, surface.faces
    workflow = cfg.load(Path(__file__).parents[1] / "config" / "config.yaml")
    info = fem.write_calculix_deck(tmp_path / "actor1.inp", v, f, workflow, n_modes=10)
    assert info["element"] == "US3" and "folds on" in info["element_reason"]
    cx.run_ccx(tmp_path / "actor1.inp")
    assert np.all(cx.parse_dat_frequencies(tmp_path / "actor1.dat") > 0)
    with pytest.raises(cx.CalculixError, match="modes.solver calculix"):
        fem.build_modal_basis(v, f, workflow | {"modes": workflow["modes"] | {"solver": "calculix"}}, n_modes=10)
    auto = fem.build_modal_basis(v, f, workflow | {"modes": workflow["modes"] | {"solver": "auto"}}, n_modes=10)
    assert auto.provenance["solver"] == "scipy" and "folds on" in auto.provenance["solver_choice"]
