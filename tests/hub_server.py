"""A local Hugging Face Hub for the test suite: a test fixture, not part of the package.

`LocalHub` speaks the part of the Hub's HTTP protocol that the real `huggingface_hub` client (1.x) and LeRobot
use to push and pull model and dataset repos, so the tests exercise the real client code end to end with no
internet. Point the client at it with `HF_ENDPOINT=<hub.url>` *before* importing `huggingface_hub`, and set
`HF_HUB_DISABLE_XET=1` (this server only speaks the legacy LFS "basic" transfer, never Xet).

Repos, commits, branches and tags live in memory; file contents live on disk, addressed by sha256, under a
temporary folder. Every token is accepted and private repos are readable by everyone. Errors carry the
`X-Error-Code` header (`RepoNotFound`, `RevisionNotFound`, `EntryNotFound`) the client turns into typed errors.

Routes (`{t}` is `models` or `datasets`; file routes drop the `datasets/` prefix for model repos):

    POST   /api/repos/create                      DELETE /api/repos/delete           POST /api/validate-yaml
    GET    /api/{t}/{id}[/revision/{rev}]         GET    /api/{t}/{id}/refs
    GET    /api/{t}/{id}/tree/{rev}[/{path}]      POST   /api/{t}/{id}/paths-info/{rev}
    GET    /api/{t}/{id}/commits/{rev}            POST   /api/{t}/{id}/preupload/{rev}
    POST   /api/{t}/{id}/commit/{rev}             POST   /api/{t}/{id}/tag/{rev}     DELETE .../tag/{tag}
    POST   /api/{t}/{id}/branch/{branch}          DELETE /api/{t}/{id}/branch/{branch}
    POST   /[datasets/]{id}.git/info/lfs/objects/batch    PUT /_lfs/{sha256}  (the upload href handed out)
    HEAD|GET /[datasets/]{id}/resolve/{rev}/{path}        (Range requests answer 206)

Use it as a context manager (`with LocalHub() as hub: ...`) or call `start()` / `stop()`; pass `port=` to
serve on a port chosen in advance (the test conftest does, because the client reads `HF_ENDPOINT` at import).
"""

from __future__ import annotations

import base64
import datetime
import fnmatch
import hashlib
import json
import re
import shutil
import tempfile
import threading
import urllib.parse
from dataclasses import dataclass, field
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import yaml

URL_PREFIX = {"model": "", "dataset": "datasets/"}  # how file URLs spell each repo type
API_TYPES = {"models": "model", "datasets": "dataset"}  # how /api/ routes spell them
LFS_POINTER = "version https://git-lfs.github.com/spec/v1\noid sha256:{oid}\nsize {size}\n"
# The Hub refuses regular (non-LFS) files of 10 MB or more; binary and .gitattributes-listed files go to LFS.
MAX_REGULAR_SIZE = 10 * 1024 * 1024
# What a new repo's first commit holds (a shortened version of the Hub's default .gitattributes).
LFS_PATTERNS = "*.bin *.safetensors *.pt *.pth *.ckpt *.npy *.npz *.pkl *.h5 *.onnx *.arrow *.parquet *.mp4"
GITATTRIBUTES = "".join(f"{p} filter=lfs diff=lfs merge=lfs -text\n" for p in LFS_PATTERNS.split())


def _now() -> str:
    """The Hub's date format, e.g. 2024-05-01T12:00:00.123Z (the client parses exactly this)."""
    return datetime.datetime.now(datetime.UTC).isoformat(timespec="milliseconds").replace("+00:00", "Z")


@dataclass(frozen=True)
class Blob:
    """A file's content as one commit sees it: its sha256 names the bytes on disk."""

    sha256: str
    size: int
    lfs: bool
    git_oid: str  # git's blob id: of the content for a regular file, of the LFS pointer for an LFS file

    @staticmethod
    def make(sha256: str, size: int, lfs: bool, content: bytes | None = None) -> Blob:
        data = LFS_POINTER.format(oid=sha256, size=size).encode() if lfs else content
        return Blob(sha256, size, lfs, hashlib.sha1(b"blob %d\0" % len(data) + data).hexdigest())

    @property
    def pointer_size(self) -> int:
        return len(LFS_POINTER.format(oid=self.sha256, size=self.size))


@dataclass
class Commit:
    id: str
    parent: str | None
    files: dict[str, Blob]  # path in repo -> content
    title: str
    message: str
    date: str


@dataclass
class Repo:
    type: str  # "model" | "dataset"
    id: str  # "namespace/name"
    private: bool
    created: str
    commits: dict[str, Commit] = field(default_factory=dict)
    branches: dict[str, str] = field(default_factory=dict)  # name -> commit id
    tags: dict[str, str] = field(default_factory=dict)  # name -> commit id


class HubError(Exception):
    """An HTTP error answer: the JSON body `{"error": message}` plus the headers the client inspects."""

    def __init__(self, status: int, message: str, code: str | None = None, headers: dict | None = None):
        super().__init__(message)
        self.status, self.message = status, message
        self.headers = {"X-Error-Message": message, **(headers or {})}
        if code:
            self.headers["X-Error-Code"] = code


Response = tuple[int, dict[str, str], bytes]  # status, headers, body


def _json_response(data, status: int = 200, headers: dict | None = None) -> Response:
    return status, {"Content-Type": "application/json", **(headers or {})}, json.dumps(data).encode()


def _flag(query: dict, name: str) -> bool:
    return query.get(name, ["false"])[0].lower() in ("1", "true")


class LocalHub:
    """An in-process Hub on `host:port` (port 0: any free port); `url` is the value for `HF_ENDPOINT`."""

    PAGE_SIZE = 1000  # entries per page of /tree and /commits (the client follows `Link: <...>; rel="next"`)

    def __init__(self, port: int = 0, host: str = "127.0.0.1", username: str = "local-user"):
        self.host, self.port, self.username = host, port, username
        self._repos: dict[tuple[str, str], Repo] = {}
        self._lock = threading.RLock()  # one request at a time touches the state
        self._blob_dir: Path | None = None
        self._server: ThreadingHTTPServer | None = None
        self._thread: threading.Thread | None = None

    @property
    def url(self) -> str:
        return f"http://{self.host}:{self.port}"

    def start(self) -> LocalHub:
        self._blob_dir = Path(tempfile.mkdtemp(prefix="local-hub-blobs-"))
        self._server = ThreadingHTTPServer((self.host, self.port), _Handler)
        self._server.hub = self  # type: ignore[attr-defined]  # read back by _Handler
        self.port = self._server.server_address[1]
        self._thread = threading.Thread(target=self._server.serve_forever, name="local-hub", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        if self._server is not None:
            self._server.shutdown()
            self._server.server_close()
            self._thread.join()
            self._server = self._thread = None
        if self._blob_dir is not None:
            shutil.rmtree(self._blob_dir, ignore_errors=True)
            self._blob_dir = None

    def __enter__(self) -> LocalHub:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    # ---- storage ----------------------------------------------------------------------------------------

    def _blob_path(self, sha256: str) -> Path:
        if not re.fullmatch(r"[0-9a-f]{64}", sha256):
            raise HubError(400, f"Invalid sha256 oid: {sha256!r}")
        return self._blob_dir / sha256

    def _store(self, data: bytes) -> Blob:
        """Keeps `data` on disk and returns it as a regular (non-LFS) file."""
        sha256 = hashlib.sha256(data).hexdigest()
        path = self._blob_path(sha256)
        if not path.exists():
            path.write_bytes(data)
        return Blob.make(sha256, len(data), lfs=False, content=data)

    def _read(self, blob: Blob) -> bytes:
        return self._blob_path(blob.sha256).read_bytes()

    def _repo(self, repo_type: str, repo_id: str) -> Repo:
        repo = self._repos.get((repo_type, repo_id))
        if repo is None:
            raise HubError(404, f"Repository not found: {repo_type} {repo_id}", "RepoNotFound")
        return repo

    def _repo_url(self, repo: Repo) -> str:
        return f"{self.url}/{URL_PREFIX[repo.type]}{repo.id}"

    def _resolve(self, repo: Repo, rev: str) -> Commit:
        """A branch, a tag, or a (unique prefix of a) commit id -> the commit."""
        sha = repo.branches.get(rev) or repo.tags.get(rev)
        if sha is None and re.fullmatch(r"[0-9a-f]{7,40}", rev):
            matches = [c for c in repo.commits if c.startswith(rev)]
            sha = matches[0] if len(matches) == 1 else None
        if sha is None:
            raise HubError(404, f"Invalid rev id: {rev}", "RevisionNotFound")
        return repo.commits[sha]

    def _new_commit(self, repo: Repo, branch: str, files: dict[str, Blob], title: str, message="") -> Commit:
        parent = repo.branches.get(branch)
        date = _now()
        content = sorted((path, blob.sha256) for path, blob in files.items())
        sha = hashlib.sha1(json.dumps([parent, title, message, date, len(repo.commits), content]).encode())
        commit = Commit(sha.hexdigest(), parent, dict(files), title, message, date)
        repo.commits[commit.id] = commit
        repo.branches[branch] = commit.id
        return commit

    def _wants_lfs(self, commit: Commit, path: str, size: int, sample: bytes) -> bool:
        """The Hub's choice for a new file: LFS if large, binary, or listed in the repo's .gitattributes."""
        if size >= MAX_REGULAR_SIZE or b"\0" in sample:
            return True
        attributes = commit.files.get(".gitattributes")
        for line in self._read(attributes).decode().splitlines() if attributes else []:
            if not line.strip() or line.startswith("#"):
                continue
            pattern, *attrs = line.split()
            target = path if "/" in pattern else path.rsplit("/", 1)[-1]
            if "filter=lfs" in attrs and fnmatch.fnmatch(target, pattern.lstrip("/")):
                return True
        return False

    # ---- tree entries -------------------------------------------------------------------------------

    @staticmethod
    def _file_entry(path: str, blob: Blob) -> dict:
        entry = {"type": "file", "oid": blob.git_oid, "size": blob.size, "path": path}
        if blob.lfs:
            entry["lfs"] = {"oid": blob.sha256, "size": blob.size, "pointerSize": blob.pointer_size}
        return entry

    @staticmethod
    def _folder_entry(path: str, commit: Commit) -> dict:
        inside = sorted((p, b.sha256) for p, b in commit.files.items() if p.startswith(path + "/"))
        oid = hashlib.sha1(json.dumps(inside).encode()).hexdigest()
        return {"type": "directory", "oid": oid, "size": 0, "path": path}

    @staticmethod
    def _folders(commit: Commit) -> set[str]:
        return {path.rsplit("/", i)[0] for path in commit.files for i in range(1, path.count("/") + 1)}

    def _tree(self, commit: Commit, folder: str, recursive: bool) -> list[dict]:
        folder = folder.strip("/")
        if folder and folder not in self._folders(commit):
            raise HubError(404, f"Folder not found: {folder}", "EntryNotFound")
        prefix = f"{folder}/" if folder else ""

        def listed(path: str) -> bool:
            return path.startswith(prefix) and (recursive or "/" not in path[len(prefix) :])

        folders = [self._folder_entry(p, commit) for p in sorted(self._folders(commit)) if listed(p)]
        return folders + [self._file_entry(p, b) for p, b in sorted(commit.files.items()) if listed(p)]

    def _paged(self, items: list, path: str, query: dict) -> Response:
        start = int(query.get("cursor", ["0"])[0])
        end = start + self.PAGE_SIZE
        headers = {}
        if end < len(items):
            next_query = urllib.parse.urlencode({**{k: v[0] for k, v in query.items()}, "cursor": end})
            headers["Link"] = f'<{self.url}{path}?{next_query}>; rel="next"'
        return _json_response(items[start:end], headers=headers)

    # ---- dispatch -------------------------------------------------------------------------------------------

    def handle(self, method: str, path: str, query: dict, headers, body: bytes) -> Response:
        parts = [urllib.parse.unquote(p) for p in path.strip("/").split("/")]
        with self._lock:
            if parts[0] == "api":
                return self._api(method, parts[1:], path, query, body)
            if parts[0] == "_lfs" and method == "PUT" and len(parts) == 2:
                if hashlib.sha256(body).hexdigest() != parts[1]:
                    raise HubError(400, "Uploaded content does not match its sha256 oid")
                self._store(body)
                return 200, {}, b""
            repo_type = "dataset" if parts[0] == "datasets" else "model"
            parts = parts[1:] if parts[0] == "datasets" else parts
            match method, parts:
                case "POST", [namespace, name, "info", "lfs", "objects", "batch"] if name.endswith(".git"):
                    return self._lfs_batch(self._repo(repo_type, f"{namespace}/{name[:-4]}"), body)
                case (("GET" | "HEAD"), [namespace, name, "resolve", rev, *file_path]) if file_path:
                    repo = self._repo(repo_type, f"{namespace}/{name}")
                    return self._download(repo, rev, "/".join(file_path), method, headers.get("Range"))
        raise HubError(404, f"No route for {method} {path}")

    def _api(self, method: str, parts: list[str], path: str, query: dict, body: bytes) -> Response:
        match method, parts:
            case "POST", ["repos", "create"]:
                return self._create_repo(json.loads(body))
            case "DELETE", ["repos", "delete"]:
                payload = json.loads(body)
                repo = self._repo(payload.get("type") or "model", self._repo_id(payload))
                del self._repos[(repo.type, repo.id)]
                return 200, {}, b""
            case "POST", ["validate-yaml"]:
                return self._validate_yaml(json.loads(body).get("content", ""))
            case _, [("models" | "datasets") as kind, namespace, name, *rest]:
                repo = self._repo(API_TYPES[kind], f"{namespace}/{name}")
                return self._repo_api(method, repo, rest, path, query, body)
        raise HubError(404, f"No route for {method} /api/{'/'.join(parts)}")

    def _repo_api(self, method: str, repo: Repo, rest: list[str], path: str, query: dict, body: bytes):
        match method, rest:
            case "GET", []:
                return self._info(repo, "main", query)
            case "GET", ["revision", rev]:
                return self._info(repo, rev, query)
            case "GET", ["refs"]:
                refs = {"converts": [], "pullRequests": []}
                for kind, prefix in (("branches", "heads"), ("tags", "tags")):
                    names = getattr(repo, kind).items()
                    refs[kind] = [
                        {"name": n, "ref": f"refs/{prefix}/{n}", "targetCommit": c} for n, c in names
                    ]
                return _json_response(refs)
            case "GET", ["tree", rev, *folder]:
                entries = self._tree(self._resolve(repo, rev), "/".join(folder), _flag(query, "recursive"))
                return self._paged(entries, path, query)
            case "POST", ["paths-info", rev]:
                commit, form = self._resolve(repo, rev), urllib.parse.parse_qs(body.decode())
                folders = self._folders(commit)
                paths = [p.strip("/") for p in form.get("paths", [])]
                files = [self._file_entry(p, commit.files[p]) for p in paths if p in commit.files]
                return _json_response(files + [self._folder_entry(p, commit) for p in paths if p in folders])
            case "GET", ["commits", rev]:
                history, commit = [], self._resolve(repo, rev)
                while commit is not None:
                    history.append({"id": commit.id, "title": commit.title, "message": commit.message})
                    history[-1].update(date=commit.date, authors=[{"user": self.username, "avatar": None}])
                    commit = repo.commits.get(commit.parent) if commit.parent else None
                return self._paged(history, path, query)
            case "POST", ["preupload", rev]:
                return self._preupload(repo, self._resolve(repo, rev), json.loads(body))
            case "POST", ["commit", rev]:
                if _flag(query, "create_pr"):
                    raise HubError(400, "The local hub does not support pull requests")
                return self._commit(repo, rev, body)
            case "POST", ["tag", rev]:
                payload, commit = json.loads(body), self._resolve(repo, rev)
                if payload["tag"] in repo.tags:
                    raise HubError(409, f"Tag {payload['tag']} already exists")
                repo.tags[payload["tag"]] = commit.id
                return _json_response({})
            case "POST", ["branch", branch]:
                payload = json.loads(body or b"{}")
                if branch in repo.branches:
                    raise HubError(409, f"Reference already exists: refs/heads/{branch}")
                repo.branches[branch] = self._resolve(repo, payload.get("startingPoint") or "main").id
                return _json_response({})
            case "DELETE", [("tag" | "branch") as kind, name]:
                refs = repo.tags if kind == "tag" else repo.branches
                if name not in refs:
                    raise HubError(404, f"Invalid rev id: {name}", "RevisionNotFound")
                if kind == "branch" and name == "main":
                    raise HubError(403, "Cannot delete the default branch")
                del refs[name]
                return _json_response({})
        raise HubError(404, f"No route for {method} {path}")

    # ---- routes ----------------------------------------------------------------------------------------

    def _repo_id(self, payload: dict) -> str:
        return f"{payload.get('organization') or self.username}/{payload['name']}"

    def _create_repo(self, payload: dict) -> Response:
        repo_type, repo_id = payload.get("type") or "model", self._repo_id(payload)
        if repo_type not in URL_PREFIX:
            raise HubError(400, f"The local hub only serves model and dataset repos, not {repo_type!r}")
        if (repo_type, repo_id) in self._repos:
            url = self._repo_url(self._repos[(repo_type, repo_id)])
            return _json_response({"error": f"You already created this {repo_type} repo", "url": url}, 409)
        private = payload.get("visibility", "private" if payload.get("private") else "public") != "public"
        repo = self._repos[(repo_type, repo_id)] = Repo(repo_type, repo_id, private, _now())
        attributes = self._store(GITATTRIBUTES.encode())
        self._new_commit(repo, "main", {".gitattributes": attributes}, "initial commit")
        return _json_response({"url": self._repo_url(repo), "name": repo_id, "id": repo_id})

    def _info(self, repo: Repo, rev: str, query: dict) -> Response:
        commit = self._resolve(repo, rev)
        siblings = []
        for path, blob in sorted(commit.files.items()):
            sibling = {"rfilename": path}
            if _flag(query, "blobs"):  # sizes and ids only on request, as on the Hub
                sibling.update(size=blob.size, blobId=blob.git_oid)
                if blob.lfs:  # the same as in a tree entry, but with "sha256" for "oid"
                    lfs = self._file_entry(path, blob)["lfs"]
                    sibling["lfs"] = {"sha256": lfs.pop("oid"), **lfs}
            siblings.append(sibling)
        info = {"_id": repo.id, "id": repo.id, "author": repo.id.split("/")[0], "sha": commit.id}
        info.update(private=repo.private, disabled=False, gated=False, downloads=0, likes=0, tags=[])
        info.update(createdAt=repo.created, lastModified=commit.date, siblings=siblings)
        if repo.type == "model":
            info["modelId"] = repo.id
        return _json_response(info)

    def _preupload(self, repo: Repo, commit: Commit, payload: dict) -> Response:
        files = []
        for file in payload["files"]:
            lfs = self._wants_lfs(commit, file["path"], file["size"], base64.b64decode(file["sample"]))
            answer = {"path": file["path"], "uploadMode": "lfs" if lfs else "regular", "shouldIgnore": False}
            old = commit.files.get(file["path"])
            if old is not None and old.lfs == lfs:  # lets the client skip files that did not change
                answer["oid"] = old.sha256 if lfs else old.git_oid
            files.append(answer)
        return _json_response({"files": files, "commitOid": commit.id})

    def _lfs_batch(self, repo: Repo, body: bytes) -> Response:
        payload = json.loads(body)
        if payload.get("operation") != "upload" or "basic" not in payload.get("transfers", ["basic"]):
            raise HubError(400, "The local hub only accepts LFS uploads with the 'basic' transfer")
        objects = []
        for obj in payload["objects"]:
            answer = {"oid": obj["oid"], "size": obj["size"], "authenticated": True}
            if not self._blob_path(obj["oid"]).exists():  # no `actions`: the client skips the upload
                answer["actions"] = {"upload": {"href": f"{self.url}/_lfs/{obj['oid']}", "expires_in": 3600}}
            objects.append(answer)
        batch = {"transfer": "basic", "objects": objects, "hash_algo": "sha256"}
        return 200, {"Content-Type": "application/vnd.git-lfs+json"}, json.dumps(batch).encode()

    def _commit(self, repo: Repo, branch: str, body: bytes) -> Response:
        if branch not in repo.branches:
            raise HubError(404, f"Branch not found: {branch}", "RevisionNotFound")
        head = repo.commits[repo.branches[branch]]
        files, header = dict(head.files), {}
        for line in body.splitlines():
            if not line.strip():
                continue
            item = json.loads(line)
            key, value = item["key"], item["value"]
            match key:
                case "header":
                    header = value
                    if value.get("parentCommit") not in (None, head.id):
                        raise HubError(412, f"The parent commit is not the head of {branch}")
                case "file":
                    files[value["path"]] = self._store(base64.b64decode(value["content"]))
                case "lfsFile":
                    if not self._blob_path(value["oid"]).exists():
                        raise HubError(422, f"The LFS object of {value['path']} was never uploaded")
                    files[value["path"]] = Blob.make(value["oid"], value["size"], lfs=True)
                case "deletedFile":
                    if files.pop(value["path"], None) is None:  # the client looks for this message:
                        message = f"A file with this name doesn't exist: {value['path']}"
                        raise HubError(404, message, "EntryNotFound")
                case "deletedFolder":
                    prefix = value["path"].strip("/") + "/"
                    doomed = [p for p in files if p.startswith(prefix)]
                    if not doomed:
                        raise HubError(404, f"No folder with this name: {value['path']}", "EntryNotFound")
                    for p in doomed:
                        del files[p]
                case _:
                    raise HubError(400, f"Unsupported commit operation: {key}")
        title, message = header.get("summary", ""), header.get("description", "")
        commit = self._new_commit(repo, branch, files, title, message)
        answer = {"success": True, "commitOid": commit.id, "pullRequestUrl": None}
        return _json_response({**answer, "commitUrl": f"{self._repo_url(repo)}/commit/{commit.id}"})

    def _download(self, repo: Repo, rev: str, path: str, method: str, range_header: str | None) -> Response:
        commit = self._resolve(repo, rev)
        blob = commit.files.get(path)
        if blob is None:  # X-Repo-Commit lets the client cache the file's absence
            raise HubError(404, f"Entry not found: {path}", "EntryNotFound", {"X-Repo-Commit": commit.id})
        data = self._read(blob)
        etag = f'"{blob.sha256 if blob.lfs else blob.git_oid}"'
        headers = {"X-Repo-Commit": commit.id, "ETag": etag, "Accept-Ranges": "bytes"}
        headers["Content-Type"] = "application/octet-stream"
        if blob.lfs:  # on the Hub these come with the redirect to the CDN; we serve the bytes directly
            headers.update({"X-Linked-Etag": headers["ETag"], "X-Linked-Size": str(blob.size)})
        status = 200
        if range_header:
            match = re.fullmatch(r"bytes=(\d*)-(\d*)", range_header.strip())
            start, end = match.groups() if match else ("x", "")
            if start == "" and end.isdigit():  # suffix range: the last `end` bytes
                start, end = str(max(blob.size - int(end), 0)), ""
            if not start.isdigit() or int(start) >= blob.size or (end and int(end) < int(start)):
                unsatisfiable = {"Content-Range": f"bytes */{blob.size}"}
                raise HubError(416, f"Bad range {range_header}", headers=unsatisfiable)
            first, last = int(start), min(int(end) if end else blob.size - 1, blob.size - 1)
            data, status = data[first : last + 1], 206
            headers["Content-Range"] = f"bytes {first}-{last}/{blob.size}"
        headers["Content-Length"] = str(len(data))
        return status, headers, b"" if method == "HEAD" else data

    @staticmethod
    def _validate_yaml(content: str) -> Response:
        """Checks that a README's front matter is a YAML mapping (the Hub checks much more)."""
        front_matter = re.match(r"^---\s*\n(.*?)\n---\s*(\n|$)", content, re.DOTALL)
        try:
            metadata = yaml.safe_load(front_matter.group(1)) if front_matter else {}
            if not isinstance(metadata, dict | None):
                raise yaml.YAMLError("the metadata must be a mapping")
        except yaml.YAMLError as error:
            return _json_response({"errors": [{"message": f"Invalid YAML: {error}"}], "warnings": []}, 400)
        return _json_response({"errors": [], "warnings": []})


class _Handler(BaseHTTPRequestHandler):
    """Reads one request, lets `LocalHub.handle` answer it, writes the answer (HTTP/1.1 keep-alive)."""

    protocol_version = "HTTP/1.1"

    def log_message(self, format, *args):  # keep test output quiet
        pass

    def _read_body(self) -> bytes:
        if self.headers.get("Transfer-Encoding", "").lower() != "chunked":
            return self.rfile.read(int(self.headers.get("Content-Length") or 0))
        chunks = []  # streamed uploads (LFS PUT of a file object) come chunked
        while size := int(self.rfile.readline().split(b";")[0].strip() or b"0", 16):
            chunks.append(self.rfile.read(size))
            self.rfile.readline()
        while self.rfile.readline() not in (b"\r\n", b"\n", b""):  # trailers
            pass
        return b"".join(chunks)

    def _serve(self) -> None:
        method, url = self.command, urllib.parse.urlsplit(self.path)
        query, body = urllib.parse.parse_qs(url.query), self._read_body()
        try:
            status, headers, body = self.server.hub.handle(method, url.path, query, self.headers, body)
        except HubError as error:
            status, headers, body = _json_response({"error": error.message}, error.status, error.headers)
        except Exception as error:  # a bug in this fixture: answer 500 and say what it was
            status, headers, body = _json_response({"error": f"{type(error).__name__}: {error}"}, 500)
        self.send_response(status)
        headers.setdefault("Content-Length", str(len(body)))  # HEAD: the length the GET would have
        for name, value in headers.items():
            self.send_header(name, value)
        self.end_headers()
        if method != "HEAD":
            self.wfile.write(body)

    do_GET = do_HEAD = do_POST = do_PUT = do_DELETE = _serve
