"""docker/Dockerfile and .dockerignore, checked without a container engine.

No Docker engine runs on the CI machine, so the image is never built there. These tests parse
docker/Dockerfile with `dockerfile-parse` and read the repository's .dockerignore to check that
  - the runtime (final) stage runs as a non-root USER, set after the last apt-get RUN;
  - it has a HEALTHCHECK on /healthz (at the port of the CMD's --addr) that fails on a 503 (`curl -f`),
    with curl installed in that stage;
  - its VOLUMEs cover the CMD's --data and every --models-root (parsed from the CMD, so they cannot
    drift apart), and those folders are chowned before VOLUME declares them;
  - .dockerignore keeps target/ and .venv/ out of the build context and keeps the build's inputs in
    (Cargo.toml, Cargo.lock, src/, shaders/ and every file src/ embeds with include_str!/include_bytes!).
Each check is also run against deliberately broken copies of the files (the `*_rejects_*` tests), so
a check that stopped detecting its property fails the suite. The vapo-synth binary is not needed.
"""

import json
import re
import shlex
from io import BytesIO
from pathlib import Path

import pytest

dockerfile_parse = pytest.importorskip(
    "dockerfile_parse", reason="pip install -r tests/python/requirements.txt (dockerfile-parse)"
)

REPO_ROOT = Path(__file__).resolve().parents[2]
DOCKERFILE = REPO_ROOT / "docker" / "Dockerfile"
DOCKERIGNORE = REPO_ROOT / ".dockerignore"

ROOT_USERS = {"root", "0"}


# --------------------------------------------------------------------------------------------------
# Dockerfile helpers


def parse(text):
    """The Dockerfile's instructions (dicts with instruction/startline/endline/value), comments dropped."""
    parser = dockerfile_parse.DockerfileParser(fileobj=BytesIO(text.encode()), env_replace=False)
    return [i for i in parser.structure if i["instruction"] != "COMMENT"]


def final_stage(text):
    """The instructions of the last stage (after the last FROM), i.e. what the runtime image is."""
    instructions = parse(text)
    froms = [n for n, i in enumerate(instructions) if i["instruction"] == "FROM"]
    assert froms, "the Dockerfile has no FROM"
    return instructions[froms[-1] + 1 :]


def of(stage, name):
    return [i for i in stage if i["instruction"] == name]


def json_or_shell(value):
    """An exec-form (JSON array) or shell-form instruction argument as a list of words."""
    value = value.strip()
    if value.startswith("["):
        return json.loads(value)
    return shlex.split(value)


def command_line(text):
    """ENTRYPOINT + CMD of the final stage as one argv (the last of each counts, as in Docker)."""
    stage = final_stage(text)
    entry = of(stage, "ENTRYPOINT")
    cmd = of(stage, "CMD")
    assert cmd, "the final stage has no CMD"
    return (json_or_shell(entry[-1]["value"]) if entry else []) + json_or_shell(cmd[-1]["value"])


def option_values(argv, option):
    """Every value of `--option v` / `--option=v` in argv."""
    values = []
    for n, arg in enumerate(argv):
        if arg == option and n + 1 < len(argv):
            values.append(argv[n + 1])
        elif arg.startswith(option + "="):
            values.append(arg[len(option) + 1 :])
    return values


def volumes(stage):
    """Every path declared by the VOLUME instructions of a stage."""
    paths = []
    for v in of(stage, "VOLUME"):
        paths += json_or_shell(v["value"])
    return {p.rstrip("/") or "/" for p in paths}


def is_apt_get(run):
    return re.search(r"\bapt-get\b", run["value"]) is not None


# --------------------------------------------------------------------------------------------------
# Dockerfile checks (each raises AssertionError when the property is missing)


def check_non_root_user(text):
    stage = final_stage(text)
    users = of(stage, "USER")
    assert users, "the final stage has no USER instruction: the image would run as root"
    last = users[-1]
    user = last["value"].split(":")[0].strip()
    assert user not in ROOT_USERS, f"the final stage's USER is root: {last['value']!r}"
    group = last["value"].split(":")[1].strip() if ":" in last["value"] else None
    assert group not in ROOT_USERS, f"the final stage's USER has the root group: {last['value']!r}"
    apt_runs = [i for i in of(stage, "RUN") if is_apt_get(i)]
    if apt_runs:
        assert last["startline"] > apt_runs[-1]["startline"], (
            f"USER {last['value']} (line {last['startline'] + 1}) comes before the last apt-get RUN "
            f"(line {apt_runs[-1]['startline'] + 1}), which then could not run as root"
        )


def check_healthcheck(text):
    stage = final_stage(text)
    checks = of(stage, "HEALTHCHECK")
    assert checks, "the final stage has no HEALTHCHECK"
    value = checks[-1]["value"]
    assert not re.match(r"\s*NONE\b", value, re.I), "the final stage disables the HEALTHCHECK (NONE)"
    assert "/healthz" in value, f"the HEALTHCHECK does not query /healthz: {value!r}"
    addrs = option_values(command_line(text), "--addr")
    assert addrs, "the CMD gives no --addr, so the HEALTHCHECK's port cannot be checked"
    port = addrs[-1].rsplit(":", 1)[-1]
    assert re.search(rf"://(127\.0\.0\.1|localhost):{port}/healthz\b", value), (
        f"the HEALTHCHECK does not query the CMD's port {port} on loopback: {value!r}"
    )
    # /healthz answers 503 when the worker has stopped: without -f/--fail curl exits 0 on it.
    if re.search(r"\bcurl\b", value):
        assert re.search(r"(^|\s)(-[a-zA-Z]*f[a-zA-Z]*|--fail)(\s|$)", value), (
            f"the HEALTHCHECK's curl lacks -f/--fail, so a 503 would pass: {value!r}"
        )
        installs = " ".join(i["value"] for i in of(stage, "RUN") if is_apt_get(i))
        assert re.search(r"\binstall\b.*\scurl(\s|$)", installs), (
            "the HEALTHCHECK uses curl but the final stage does not apt-get install it"
        )


def check_volumes(text):
    argv = command_line(text)
    models_roots = option_values(argv, "--models-root")
    data = option_values(argv, "--data")
    assert models_roots, f"the CMD gives no --models-root: {argv}"
    assert data, f"the CMD gives no --data: {argv}"
    declared = volumes(final_stage(text))
    for path in data + models_roots:
        assert path.rstrip("/") in declared, (
            f"{path} (from the CMD {argv}) is not a VOLUME of the final stage (VOLUMEs: {sorted(declared)})"
        )
    assert "/models" in declared and "/data" in declared, f"VOLUMEs: {sorted(declared)}"


def check_volume_ownership(text):
    """The declared folders are chowned in a RUN before the VOLUME (later changes would be discarded)."""
    stage = final_stage(text)
    vols = of(stage, "VOLUME")
    assert vols, "the final stage has no VOLUME"
    first_volume = vols[0]["startline"]
    runs = " ".join(i["value"] for i in of(stage, "RUN") if i["startline"] < first_volume)
    chowns = " ".join(re.findall(r"\bchown\b[^&;|]*", runs))
    for path in volumes(stage):
        assert re.search(rf"(^|\s){re.escape(path)}/?(\s|$)", chowns), (
            f"VOLUME {path} is not chowned by a RUN before the VOLUME instruction"
        )


# --------------------------------------------------------------------------------------------------
# .dockerignore: Docker's matching rules (moby/patternmatcher), enough for these patterns


def dockerignore_patterns(text):
    """(negated, regex) per pattern line, in order; comments and blank lines dropped."""
    patterns = []
    for line in text.splitlines():
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        negated = line.startswith("!")
        if negated:
            line = line[1:].strip()
        line = re.sub(r"/+", "/", line).strip("/")
        if line.startswith("./"):
            line = line[2:]
        patterns.append((negated, re.compile(glob_regex(line))))
    return patterns


def glob_regex(pattern):
    """A .dockerignore glob as an anchored regex over '/'-separated relative paths."""
    out, n = "", 0
    while n < len(pattern):
        if pattern.startswith("**/", n):
            out, n = out + "(?:.*/)?", n + 3
        elif pattern.startswith("**", n):
            out, n = out + ".*", n + 2
        elif pattern[n] == "*":
            out, n = out + "[^/]*", n + 1
        elif pattern[n] == "?":
            out, n = out + "[^/]", n + 1
        elif pattern[n] == "[":
            end = pattern.find("]", n + 1)
            if end < 0:
                out, n = out + re.escape("["), n + 1
            else:
                # Go's syntax, `[^...]` negates, as in a regex.
                out, n = out + "[" + pattern[n + 1 : end].replace("\\", "\\\\") + "]", end + 1
        else:
            out, n = out + re.escape(pattern[n]), n + 1
    return "^" + out + "$"


def excluded(path, patterns):
    """Whether `path` (relative to the context root) is left out: the last pattern matching the path or
    one of its parent folders decides."""
    parts = path.strip("/").split("/")
    candidates = ["/".join(parts[: k + 1]) for k in range(len(parts))]
    result = False
    for negated, regex in patterns:
        if any(regex.match(c) for c in candidates):
            result = not negated
    return result


def embedded_files():
    """Files the build embeds: include_str!/include_bytes! paths in src/, relative to the repository."""
    found = set()
    for rs in (REPO_ROOT / "src").rglob("*.rs"):
        for rel in re.findall(r'include_(?:str|bytes)!\(\s*"([^"]+)"\s*\)', rs.read_text(errors="replace")):
            found.add((rs.parent / rel).resolve().relative_to(REPO_ROOT).as_posix())
    return sorted(found)


MUST_EXCLUDE = [
    "target",
    "target/release/vapo-synth",
    ".venv",
    ".venv/bin/python",
    ".git",
    "tests/python/__pycache__",
    ".pytest_cache",
]
MUST_KEEP = ["Cargo.toml", "Cargo.lock", "src", "src/main.rs", "src/lib.rs", "shaders", "shaders/pbr.wgsl"]


def check_dockerignore(text, embedded):
    assert text is not None, f"{DOCKERIGNORE} does not exist: `COPY . .` would send target/ and .venv/"
    patterns = dockerignore_patterns(text)
    for path in MUST_EXCLUDE:
        assert excluded(path, patterns), f".dockerignore does not exclude {path}"
    for path in MUST_KEEP + embedded:
        assert not excluded(path, patterns), f".dockerignore excludes {path}, which the release build needs"


# --------------------------------------------------------------------------------------------------
# The checks on the repository's files


@pytest.fixture(scope="module")
def dockerfile_text():
    return DOCKERFILE.read_text()


@pytest.fixture(scope="module")
def dockerignore_text():
    return DOCKERIGNORE.read_text() if DOCKERIGNORE.is_file() else None


def test_runtime_runs_as_non_root_after_apt_get(dockerfile_text):
    check_non_root_user(dockerfile_text)


def test_runtime_has_healthcheck_on_healthz(dockerfile_text):
    check_healthcheck(dockerfile_text)


def test_volumes_cover_cmd_data_and_models_root(dockerfile_text):
    check_volumes(dockerfile_text)


def test_volume_folders_owned_before_volume(dockerfile_text):
    check_volume_ownership(dockerfile_text)


def test_embedded_files_found():
    # Guards the include_str! scan itself: an empty list would make the keep-check below vacuous.
    files = embedded_files()
    assert "src/server/openapi_paths.json" in files and any(f.startswith("shaders/") for f in files), files
    for f in files:
        assert (REPO_ROOT / f).is_file(), f


def test_dockerignore_excludes_outputs_and_keeps_build_inputs(dockerignore_text):
    check_dockerignore(dockerignore_text, embedded_files())


# --------------------------------------------------------------------------------------------------
# The checks fail on broken copies (mutations of the real files, never written to disk)


def drop(text, name, stage_only=True):
    """`text` without the final stage's `name` instructions (or all of them)."""
    instructions = final_stage(text) if stage_only else parse(text)
    lines = text.splitlines(keepends=True)
    gone = {n for i in instructions if i["instruction"] == name for n in range(i["startline"], i["endline"] + 1)}
    return "".join(line for n, line in enumerate(lines) if n not in gone)


def replace(text, name, new):
    """`text` with the final stage's last `name` instruction replaced by the line `new`."""
    target = of(final_stage(text), name)[-1]
    lines = text.splitlines(keepends=True)
    return "".join(lines[: target["startline"]] + [new + "\n"] + lines[target["endline"] + 1 :])


def move_into_build_stage(text, name):
    """`text` with the final stage's `name` instructions moved to just after the first FROM."""
    moved = [i for i in final_stage(text) if i["instruction"] == name]
    lines = text.splitlines(keepends=True)
    block = [line for i in moved for line in lines[i["startline"] : i["endline"] + 1]]
    rest = drop(text, name).splitlines(keepends=True)
    first_from = next(i for i in parse(text) if i["instruction"] == "FROM")["startline"]
    return "".join(rest[: first_from + 1] + block + rest[first_from + 1 :])


def user_before_apt(text):
    """`text` with the final stage's USER moved to just before its first apt-get RUN."""
    user = of(final_stage(text), "USER")[-1]
    apt = next(i for i in of(final_stage(text), "RUN") if is_apt_get(i))
    lines = text.splitlines(keepends=True)
    user_lines = lines[user["startline"] : user["endline"] + 1]
    kept = [line for n, line in enumerate(lines) if not user["startline"] <= n <= user["endline"]]
    return "".join(kept[: apt["startline"]] + user_lines + kept[apt["startline"] :])


def sub(pattern, new):
    def mutate(text):
        out = re.sub(pattern, new, text, flags=re.M)
        assert out != text, f"mutation {pattern!r} no longer applies to the Dockerfile"
        return out

    return mutate


DOCKERFILE_MUTATIONS = {
    check_non_root_user: {
        "no USER": lambda t: drop(t, "USER"),
        "USER root": lambda t: replace(t, "USER", "USER root"),
        "USER 0": lambda t: replace(t, "USER", "USER 0"),
        "USER 0:0": lambda t: replace(t, "USER", "USER 0:0"),
        "USER nobody:root": lambda t: replace(t, "USER", "USER nobody:root"),
        "USER before apt-get": user_before_apt,
        "USER only in the build stage": lambda t: move_into_build_stage(t, "USER"),
        "USER root after a non-root USER": lambda t: t + "USER root\n",
    },
    check_healthcheck: {
        "no HEALTHCHECK": lambda t: drop(t, "HEALTHCHECK"),
        "HEALTHCHECK NONE": lambda t: replace(t, "HEALTHCHECK", "HEALTHCHECK NONE"),
        "HEALTHCHECK on /": sub(r"/healthz\b", "/"),
        "HEALTHCHECK only in the build stage": lambda t: move_into_build_stage(t, "HEALTHCHECK"),
        "CMD on another port": sub(r'"--addr", "0\.0\.0\.0:8080"', '"--addr", "0.0.0.0:9090"'),
        "curl without -f": lambda t: replace(
            t, "HEALTHCHECK", "HEALTHCHECK --interval=30s CMD curl -sS http://127.0.0.1:8080/healthz || exit 1"
        ),
        "curl not installed": sub(r"(apt-get install .*?) curl\b", r"\1"),
    },
    check_volumes: {
        "no VOLUME": lambda t: drop(t, "VOLUME"),
        "only /data": lambda t: replace(t, "VOLUME", 'VOLUME ["/data"]'),
        "only /models": lambda t: replace(t, "VOLUME", "VOLUME /models"),
        "CMD's --models-root drifted": sub(r'"--models-root", "/models"', '"--models-root", "/srv/models"'),
        "VOLUME only in the build stage": lambda t: move_into_build_stage(t, "VOLUME"),
    },
    check_volume_ownership: {
        "no chown": sub(r" \\\n && chown [^\n]*", ""),
        "chown after VOLUME": lambda t: sub(r" \\\n && chown [^\n]*", "")(t) + "RUN chown vapo:vapo /data /models\n",
        "no VOLUME": lambda t: drop(t, "VOLUME"),
    },
}


@pytest.mark.parametrize(
    "check,name",
    [(check, name) for check, cases in DOCKERFILE_MUTATIONS.items() for name in cases],
    ids=lambda v: v.__name__ if callable(v) else v,
)
def test_dockerfile_check_rejects_broken_copy(dockerfile_text, check, name):
    broken = DOCKERFILE_MUTATIONS[check][name](dockerfile_text)
    assert broken != dockerfile_text
    with pytest.raises(AssertionError):
        check(broken)


def drop_lines(pattern):
    def mutate(text):
        out = "".join(l for l in text.splitlines(keepends=True) if not re.fullmatch(pattern, l.strip()))
        assert out != text, f"mutation dropping {pattern!r} no longer applies to .dockerignore"
        return out

    return mutate


DOCKERIGNORE_MUTATIONS = {
    "missing file": lambda t: None,
    "empty": lambda t: "",
    "target kept": drop_lines(r"(\*\*/)?/?target/?"),
    ".venv kept": drop_lines(r"(\*\*/)?/?\.venv/?"),
    "target re-included": lambda t: t + "!target\n",
    "src excluded": lambda t: t + "src\n",
    "src excluded by a glob": lambda t: t + "**/*.rs\n",
    "Cargo.toml excluded": lambda t: t + "*.toml\n",
    "Cargo.lock excluded": lambda t: t + "Cargo.lock\n",
    "shaders excluded": lambda t: t + "shaders/\n",
    "embedded example excluded": lambda t: t + "examples\n",
    "everything excluded": lambda t: t + "*\n",
}


@pytest.mark.parametrize("name", list(DOCKERIGNORE_MUTATIONS))
def test_dockerignore_check_rejects_broken_copy(dockerignore_text, name):
    assert dockerignore_text is not None, f"{DOCKERIGNORE} does not exist"
    broken = DOCKERIGNORE_MUTATIONS[name](dockerignore_text)
    with pytest.raises(AssertionError):
        check_dockerignore(broken, embedded_files())


@pytest.mark.parametrize(
    "pattern,path,want",
    [
        ("target", "target/release/x", True),
        ("target", "src/target", False),
        ("**/target", "a/b/target/x", True),
        ("/out/", "out/x.png", True),
        ("out", "bench/out", False),
        ("bench/out", "bench/out/r.json", True),
        ("*.toml", "Cargo.toml", True),
        ("*.toml", "a/Cargo.toml", False),
        ("**/*.pyc", "tests/python/x.pyc", True),
        ("s?ts", "sets/0", True),
        ("[a-c]argo.lock", "Cargo.lock", False),
    ],
)
def test_dockerignore_matcher(pattern, path, want):
    # The matcher above follows Docker's rules: patterns are anchored at the context root, `*` and `?`
    # stay within one path segment, `**` spans segments, and a match on a folder covers its contents.
    assert excluded(path, dockerignore_patterns(pattern)) is want
