"""An in-process fake of the Hugging Face hub's HTTP API, for testing the real push path.

Everything above the network runs for real: LeRobot's `push_to_hub`, `HfApi.create_repo`,
`upload_folder` (huggingface_hub's streamed upload pipeline when hf_xet is installed, its single
commit otherwise), `RepoCard.push_to_hub`, the tag calls, huggingface_hub's own request hooks,
retries and error mapping. Only the transport is replaced: huggingface_hub sends every request
through one shared `httpx.Client` built by a factory it lets callers swap
(`set_client_factory`), and here that client's transport is an `httpx.MockTransport` whose
handler is `FakeHub.handle`. Nothing else is allowed out: other sockets are refused and
recorded, and proxy variables point at a closed port for any client outside Python.

`FakeHub.handle` implements only what the push path calls (found by running it and reading
huggingface_hub 1.x): repo creation, preupload, NDJSON commits, README YAML validation, repo
info, tag creation and deletion, the agent-harness list the upload's progress display reads, and
file downloads (`/<repo>/resolve/main/<path>`, what `from_pretrained` fetches). Any other request is answered 501 and recorded in
`unexpected`, so a test cannot pass while the client does something the fake does not
understand; the fixture asserts that list is empty.

Files live in `root/<type>s/<namespace>/<name>/`, one folder per repo holding its `main` branch.
The preupload answer is "regular" for every file, so file contents travel base64 inside the
commit payload and neither LFS nor Xet storage (which would need a storage server of its own)
is ever involved; a commit that refers to LFS or Xet content is refused.
"""

from __future__ import annotations

import base64
import contextlib
import hashlib
import json
import re
import socket
import threading
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath
from urllib.parse import unquote

import httpx
import yaml

TOKEN = "hf_fake_token_for_tests"  # a token the fake accepts; the real hub would not
USER = "user"  # whose token it is

_REPO = r"/api/(?P<kind>models|datasets|spaces)/(?P<repo>[^/]+/[^/]+)"
_RESOLVE = r"/(?:(?P<kind>datasets|spaces)/)?(?P<repo>[^/]+/[^/]+)/resolve/(?P<rev>[^/]+)/(?P<path>.+)"
ROUTES = [  # (method, path pattern, handler name)
    ("POST", re.compile(r"/api/repos/create"), "create_repo"),
    ("POST", re.compile(r"/api/validate-yaml"), "validate_yaml"),
    ("GET", re.compile(r"/api/agent-harnesses"), "agent_harnesses"),
    ("GET", re.compile(_REPO + r"(?:/revision/(?P<rev>[^/]+))?"), "repo_info"),
    ("POST", re.compile(_REPO + r"/preupload/(?P<rev>[^/]+)"), "preupload"),
    ("POST", re.compile(_REPO + r"/commit/(?P<rev>[^/]+)"), "commit"),
    ("POST", re.compile(_REPO + r"/tag/(?P<rev>[^/]+)"), "create_tag"),
    ("DELETE", re.compile(_REPO + r"/tag/(?P<tag>[^/]+)"), "delete_tag"),
    # downloads (hf_hub_download: HEAD for the metadata, then GET), model repos' URLs
    ("HEAD", re.compile(_RESOLVE), "resolve"),
    ("GET", re.compile(_RESOLVE), "resolve"),
]


def _route(method: str, path: str) -> tuple[str, dict[str, str]] | None:
    """The handler name for a request and the URL parts it takes (repo id, revision, tag)."""
    for route_method, pattern, name in ROUTES:
        match = pattern.fullmatch(path)
        if route_method == method and match:
            return name, {k: unquote(v) for k, v in match.groupdict().items() if v is not None}
    return None


def git_blob_oid(content: bytes) -> str:
    """The id git (and the hub) gives a regular file: sha1 of a "blob <size>\\0" header + bytes.
    huggingface_hub compares it with its own hash of the local file to skip unchanged files."""
    return hashlib.sha1(b"blob %d\0" % len(content) + content).hexdigest()


def _error(status: int, message: str, code: str | None = None) -> httpx.Response:
    # The hub names the kind of error in X-Error-Code; huggingface_hub maps it to an exception
    # class (RepoNotFound -> RepositoryNotFoundError, RevisionNotFound -> RevisionNotFoundError).
    headers = {"X-Error-Message": message} | ({"X-Error-Code": code} if code else {})
    return httpx.Response(status, json={"error": message}, headers=headers)


@dataclass
class Fault:
    """The next `times` requests to `route` fail with `error`: an HTTP status the hub answers,
    or an httpx transport error class (raised as if the connection had failed). With `adding`,
    only commits that add that file count."""

    route: str
    error: int | type[httpx.TransportError]
    times: int = 1
    adding: str | None = None


@dataclass
class Repo:
    folder: Path
    head: str | None = None  # oid of the last commit on main; None while the repo is empty
    tags: dict[str, str] = field(default_factory=dict)
    commits: list[dict] = field(default_factory=list)  # {"oid", "summary", "files"} per commit


class FakeHub:
    def __init__(self, root: Path) -> None:
        self.root = Path(root)
        self.repos: dict[tuple[str, str], Repo] = {}
        self.requests: list[str] = []  # "METHOD /path" of every request, in order
        self.unexpected: list[str] = []  # requests (or connections) the fake does not serve
        self.faults: list[Fault] = []
        self.injected = 0  # faults that fired
        self.lock = threading.Lock()  # the push runs in HubSync's thread and the pipeline's

    # -- what tests use ---------------------------------------------------------------------

    def fail(
        self,
        route: str,
        error: int | type[httpx.TransportError],
        times: int = 1,
        adding: str | None = None,
    ) -> None:
        self.faults.append(Fault(route, error, times, adding))

    def repo(self, repo_id: str, repo_type: str = "dataset") -> Repo:
        return self.repos[(repo_type, repo_id)]

    def files(self, repo_id: str, repo_type: str = "dataset") -> dict[str, bytes]:
        """Path in repo -> content, of the repo's main branch."""
        folder = self.repo(repo_id, repo_type).folder
        return {p.relative_to(folder).as_posix(): p.read_bytes() for p in folder.rglob("*") if p.is_file()}

    @contextlib.contextmanager
    def serving(self, monkeypatch) -> Iterator[FakeHub]:
        """Route huggingface_hub's HTTP through this fake for the duration of the block."""
        from huggingface_hub import constants
        from huggingface_hub.utils import _detect_agent, _http

        # The test environment sets HF_HUB_OFFLINE=1 (tests/conftest.py), which makes
        # huggingface_hub's request hook refuse every request. The flag is read once at import
        # into `constants.HF_HUB_OFFLINE`, and `is_offline_mode()` and the hook read that.
        monkeypatch.setattr(constants, "HF_HUB_OFFLINE", False)
        monkeypatch.setenv("HF_TOKEN", TOKEN)  # read on each call by huggingface_hub's get_token()
        # The upload pipeline's progress display asks the hub, once per process, for its list of
        # AI-agent harnesses and caches it under HF_HOME. Start each test without that cache (so
        # the request is made, and answered, every time) and keep the file out of HF_HOME.
        monkeypatch.setattr(_detect_agent, "_registry", None)
        monkeypatch.setattr(constants, "AGENT_HARNESSES_PATH", str(self.root / ".agent_harnesses.json"))
        # Anything that opens its own connection instead of using huggingface_hub's client
        # fails: Python sockets are refused below; a client outside Python (hf_xet's Rust
        # transfer client, if it were ever reached) honours these and meets a closed port.
        for name in ("HTTP_PROXY", "HTTPS_PROXY", "ALL_PROXY", "http_proxy", "https_proxy", "all_proxy"):
            monkeypatch.setenv(name, "http://127.0.0.1:9")
        for name in ("NO_PROXY", "no_proxy"):
            monkeypatch.delenv(name, raising=False)
        real_connect = socket.socket.connect

        def refuse(sock, address):
            if sock.family in (socket.AF_INET, socket.AF_INET6):
                self.unexpected.append(f"socket connect to {address}")
                raise ConnectionRefusedError(f"tests/online/fake_hub.py: no network in tests ({address})")
            return real_connect(sock, address)

        monkeypatch.setattr(socket.socket, "connect", refuse)
        monkeypatch.setattr(socket.socket, "connect_ex", refuse)

        def client() -> httpx.Client:
            # The same options as huggingface_hub's default_client_factory (its request hook
            # included: offline check, request ids), with the transport swapped. trust_env=False
            # because httpx mounts a real transport for proxy variables found in the
            # environment, and those mounts would take requests away from the fake.
            return httpx.Client(
                transport=httpx.MockTransport(self.handle),
                event_hooks={"request": [_http.hf_request_event_hook]},
                follow_redirects=True,
                timeout=None,
                trust_env=False,
            )

        def async_client() -> httpx.AsyncClient:
            return httpx.AsyncClient(
                transport=httpx.MockTransport(self.handle),
                event_hooks={"request": [_http.async_hf_request_event_hook]},
                follow_redirects=True,
                timeout=None,
                trust_env=False,
            )

        previous = _http._GLOBAL_CLIENT_FACTORY, _http._GLOBAL_ASYNC_CLIENT_FACTORY
        _http.set_client_factory(client)  # also closes the shared client built before, if any
        _http.set_async_client_factory(async_client)
        try:
            yield self
        finally:
            _http.set_client_factory(previous[0])
            _http.set_async_client_factory(previous[1])

    # -- the server side ----------------------------------------------------------------------

    def handle(self, request: httpx.Request) -> httpx.Response:
        """MockTransport's handler: one request in, one response out (or a transport error)."""
        path = request.url.path
        with self.lock:
            self.requests.append(f"{request.method} {path}")
            route = _route(request.method, path)
            if route is None:
                return self._unexpected(request, "no such endpoint in the fake")
            name, args = route
            # Repo calls need the token. The YAML check and the agent registry are public:
            # RepoCard.validate and the registry fetch send no credentials; downloads of a
            # public repo need none either.
            public = name in ("validate_yaml", "agent_harnesses", "resolve")
            if not public and request.headers.get("authorization") != f"Bearer {TOKEN}":
                return _error(401, "Invalid credentials in Authorization header")
            body = request.content
            fault = self._fault(name, body)
            if fault is not None:
                self.injected += 1
                if isinstance(fault.error, int):
                    return _error(fault.error, f"injected failure of {name}")
                raise fault.error(f"injected failure of {name}", request=request)
            return getattr(self, "_" + name)(request, body, **args)

    def _fault(self, route: str, body: bytes) -> Fault | None:
        for fault in self.faults:
            if fault.route != route or fault.times <= 0:
                continue
            if fault.adding is not None and fault.adding not in self._commit_paths(body):
                continue
            fault.times -= 1
            return fault
        return None

    @staticmethod
    def _commit_paths(body: bytes) -> set[str]:
        lines = [json.loads(line) for line in body.splitlines() if line.strip()]
        return {line["value"].get("path") for line in lines if line.get("key") != "header"}

    def _unexpected(self, request: httpx.Request, why: str) -> httpx.Response:
        # 501: not among the statuses huggingface_hub retries (408, 429, 500, 502-504), so the
        # push fails at once, with a message that says what the fake did not understand.
        self.unexpected.append(f"{request.method} {request.url} ({why})")
        return _error(501, f"fake hub: {why}: {request.method} {request.url.path}")

    def _find(self, kind: str, repo_id: str) -> Repo | None:
        return self.repos.get((kind.removesuffix("s"), repo_id))  # "datasets" in URLs

    def _main(self, request: httpx.Request, kind: str, repo: str, rev: str) -> Repo | httpx.Response:
        """The repo a request names, or the hub's error when it or the revision is missing.
        Only `main` exists: LeRobot pushes without a branch, so nothing else should be asked for."""
        found = self._find(kind, repo)
        if found is None:
            return _error(404, f"Repository not found: {repo}", "RepoNotFound")
        if rev != "main":
            return self._unexpected(request, f"revision {rev!r}; the fake has only main")
        return found

    def _create_repo(self, request: httpx.Request, body: bytes) -> httpx.Response:
        payload = json.loads(body)
        repo_type = payload.get("type") or "model"
        repo_id = f"{payload.get('organization') or USER}/{payload['name']}"
        url = f"{request.url.scheme}://{request.url.host}/{'' if repo_type == 'model' else repo_type + 's/'}{repo_id}"
        if (repo_type, repo_id) in self.repos:
            # What the hub answers; create_repo(exist_ok=True), which LeRobot uses, accepts it.
            return httpx.Response(409, json={"error": "You already created this repo", "url": url})
        folder = self.root / f"{repo_type}s" / repo_id
        folder.mkdir(parents=True)
        self.repos[(repo_type, repo_id)] = Repo(folder)
        return httpx.Response(200, json={"url": url, "name": repo_id})

    def _validate_yaml(self, request: httpx.Request, body: bytes) -> httpx.Response:
        # Sent before a README.md is committed; the hub checks the card's YAML metadata block.
        content = json.loads(body)["content"]
        block = re.match(r"---\n(.*?)\n---\n", content, re.DOTALL)
        try:
            if not isinstance(yaml.safe_load(block.group(1)) if block else {}, dict):
                raise yaml.YAMLError("metadata is not a mapping")
        except yaml.YAMLError as err:
            return httpx.Response(400, json={"errors": [{"message": str(err)}], "warnings": []})
        return httpx.Response(200, json={"errors": [], "warnings": []})

    def _agent_harnesses(self, request: httpx.Request, body: bytes) -> httpx.Response:
        return httpx.Response(200, json={"standardEnvVars": [], "harnesses": {}})  # no agents known

    def _repo_info(self, request: httpx.Request, body: bytes, kind: str, repo: str, rev: str = "main"):
        # huggingface_hub asks for it when a commit turns out to change nothing (every file's
        # oid already matches), to report the commit that is already there.
        found = self._main(request, kind, repo, rev)
        if isinstance(found, httpx.Response):
            return found
        files = sorted(p.relative_to(found.folder).as_posix() for p in found.folder.rglob("*") if p.is_file())
        return httpx.Response(
            200,
            json={
                "id": repo,
                "sha": found.head,
                "private": False,
                "siblings": [{"rfilename": f} for f in files],
            },
        )

    def _preupload(self, request: httpx.Request, body: bytes, kind: str, repo: str, rev: str):
        found = self._main(request, kind, repo, rev)
        if isinstance(found, httpx.Response):
            return found
        answer = []
        for entry in json.loads(body)["files"]:
            target = self._target(found, entry["path"])
            if target is None:
                return _error(400, f"invalid path {entry['path']!r}")
            info = {"path": entry["path"], "uploadMode": "regular", "shouldIgnore": False}
            if target.is_file():
                info["oid"] = git_blob_oid(target.read_bytes())  # the hub tells what it already has
            answer.append(info)
        return httpx.Response(200, json={"files": answer})

    def _commit(self, request: httpx.Request, body: bytes, kind: str, repo: str, rev: str):
        found = self._main(request, kind, repo, rev)
        if isinstance(found, httpx.Response):
            return found
        if request.headers.get("content-type") != "application/x-ndjson":
            return self._unexpected(request, "commit payload is not NDJSON")
        lines = [json.loads(line) for line in body.splitlines() if line.strip()]
        if not lines or lines[0].get("key") != "header":
            return _error(400, "commit payload must start with a header line")
        header = lines[0]["value"]
        if header.get("parentCommit") not in (None, found.head):
            return _error(412, "A commit has happened since the parent commit")
        # A commit is atomic on the hub: read every operation before touching the repo.
        writes: dict[Path, bytes] = {}
        for line in lines[1:]:
            value = line.get("value", {})
            target = self._target(found, value.get("path", ""))
            if target is None:
                return _error(400, f"invalid path {value.get('path')!r}")
            if line.get("key") == "file" and value.get("encoding") == "base64":
                writes[target] = base64.b64decode(value["content"], validate=True)
            else:  # lfsFile (content in LFS/Xet storage), deletions, anything else
                return self._unexpected(request, f"commit operation {line.get('key')!r}")
        for target, content in writes.items():
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_bytes(content)
        oid = hashlib.sha1((found.head or "").encode() + body).hexdigest()
        files = sorted(t.relative_to(found.folder).as_posix() for t in writes)
        found.commits.append({"oid": oid, "summary": header.get("summary"), "files": files})
        found.head = oid
        base = f"{request.url.scheme}://{request.url.host}/{'' if kind == 'models' else kind + '/'}{repo}"
        return httpx.Response(
            200, json={"success": True, "commitOid": oid, "commitUrl": f"{base}/commit/{oid}"}
        )

    def _create_tag(self, request: httpx.Request, body: bytes, kind: str, repo: str, rev: str):
        found = self._main(request, kind, repo, rev)
        if isinstance(found, httpx.Response):
            return found
        tag = json.loads(body)["tag"]
        if found.head is None:
            return _error(404, f"Revision not found: {rev} (empty repo)", "RevisionNotFound")
        if tag in found.tags:
            return _error(409, f"Tag {tag} already exists")
        found.tags[tag] = found.head
        return httpx.Response(200, json={"name": tag, "ref": f"refs/tags/{tag}", "targetCommit": found.head})

    def _delete_tag(self, request: httpx.Request, body: bytes, kind: str, repo: str, tag: str):
        found = self._find(kind, repo)
        if found is None:
            return _error(404, f"Repository not found: {repo}", "RepoNotFound")
        if found.tags.pop(tag, None) is None:
            # LeRobot deletes the version tag before re-creating it and expects exactly this
            # error (RevisionNotFoundError) when it is not there yet.
            return _error(404, f"Invalid rev id: {tag}", "RevisionNotFound")
        return httpx.Response(200, json={})

    def _resolve(
        self, request: httpx.Request, body: bytes, repo: str, rev: str, path: str, kind: str = "models"
    ):
        # A file of a repo's main branch, with the headers huggingface_hub's download reads:
        # the commit it belongs to, its etag (the git blob id of a regular file) and its size.
        found = self._main(request, kind, repo, rev)
        if isinstance(found, httpx.Response):
            return found
        target = self._target(found, path)
        if target is None or not target.is_file():
            return _error(404, f"Entry not found: {path}", "EntryNotFound")
        content = target.read_bytes()
        headers = {
            "X-Repo-Commit": found.head or "",
            "ETag": f'"{git_blob_oid(content)}"',
            "Content-Length": str(len(content)),
        }
        return httpx.Response(200, headers=headers, content=b"" if request.method == "HEAD" else content)

    @staticmethod
    def _target(repo: Repo, path_in_repo: str) -> Path | None:
        """Where a file of the repo lives on disk; None for a path that would leave the repo."""
        path = PurePosixPath(path_in_repo)
        if not path_in_repo or path.is_absolute() or ".." in path.parts or path.parts[0] == ".git":
            return None
        return repo.folder.joinpath(*path.parts)
