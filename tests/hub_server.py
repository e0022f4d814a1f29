"""A small Hugging Face Hub-protocol server for the tests (stdlib only, in memory, 127.0.0.1).

It re-implements the part of the Hub's HTTP API that huggingface_hub 1.x uses (with
``HF_HUB_DISABLE_XET=1``) for create_repo / upload_folder / tags / refs / repo_info / tree /
snapshot_download / hf_hub_download -- enough for LeRobot's dataset and policy push and pull.
It checks protocol compatibility with a local re-implementation, not with the production Hub;
``tests/test_hub.py::test_hub_protocol_contract`` pins the response shapes the client relies on.

Failure injection: ``server.hub.fail[kind] = n`` answers the next ``n`` requests of ``kind``
(``lfs_put``, ``commit``, ``preupload``, ``tag``) with HTTP 507 (a code the client does not retry).
"""

from __future__ import annotations

import base64
import gzip
import hashlib
import json
import re
import threading
from dataclasses import dataclass, field
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from urllib.parse import parse_qs, unquote, urlparse

LFS_SUFFIXES = (".parquet", ".mp4", ".safetensors", ".bin", ".png", ".rrd")


def git_blob_sha1(data: bytes) -> str:
    return hashlib.sha1(b"blob %d\0" % len(data) + data).hexdigest()


@dataclass
class Repo:
    repo_type: str
    repo_id: str
    private: bool = False
    commits: list[tuple[str, dict[str, bytes], str]] = field(default_factory=list)  # (sha, files, message)
    branches: dict[str, str] = field(default_factory=dict)
    tags: dict[str, str] = field(default_factory=dict)

    def resolve(self, rev: str | None) -> str | None:
        rev = unquote(rev or "main")
        if rev in self.branches:
            return self.branches[rev]
        if rev in self.tags:
            return self.tags[rev]
        for sha, _, _ in self.commits:
            if sha == rev:
                return sha
        return None

    def files_at(self, sha: str) -> dict[str, bytes]:
        for c, files, _ in self.commits:
            if c == sha:
                return files
        raise KeyError(sha)


class Hub:
    def __init__(self) -> None:
        self.repos: dict[tuple[str, str], Repo] = {}
        self.lfs: dict[str, bytes] = {}
        self.fail: dict[str, int] = {}
        self.requests: list[tuple[str, str]] = []
        self.lock = threading.RLock()
        self._n = 0

    def new_sha(self, seed: str) -> str:
        self._n += 1
        return hashlib.sha1(f"{self._n}:{seed}".encode()).hexdigest()

    def should_fail(self, kind: str) -> bool:
        with self.lock:
            if self.fail.get(kind, 0) > 0:
                self.fail[kind] -= 1
                return True
        return False

    def create(self, repo_type: str, repo_id: str, private: bool) -> Repo:
        repo = Repo(repo_type, repo_id, private)
        sha = self.new_sha(repo_id)
        repo.commits.append((sha, {".gitattributes": b"*.parquet filter=lfs\n*.mp4 filter=lfs\n"}, "initial commit"))
        repo.branches["main"] = sha
        self.repos[(repo_type, repo_id)] = repo
        return repo


_TYPES = {"models": "model", "datasets": "dataset", "spaces": "space"}
_PREFIX = {"model": "", "dataset": "datasets/", "space": "spaces/"}


class Handler(BaseHTTPRequestHandler):
    protocol_version = "HTTP/1.1"
    hub: Hub

    def log_message(self, *args) -> None:  # quiet
        pass

    # ------------------------------------------------------------------ plumbing
    def _body(self) -> bytes:
        n = int(self.headers.get("Content-Length") or 0)
        data = self.rfile.read(n) if n else b""
        if self.headers.get("Content-Encoding") == "gzip":
            data = gzip.decompress(data)
        return data

    def _send(self, code: int, obj=None, headers: dict | None = None, raw: bytes | None = None,
              head: bool = False) -> None:
        body = raw if raw is not None else (json.dumps(obj).encode() if obj is not None else b"")
        self.send_response(code)
        self.send_header("Content-Type", "application/json" if raw is None else "application/octet-stream")
        self.send_header("Content-Length", str(len(body)))
        for k, v in (headers or {}).items():
            self.send_header(k, v)
        self.end_headers()
        if not head:
            self.wfile.write(body)

    def _error(self, code: int, msg: str, kind: str | None = None) -> None:
        headers = {"X-Error-Message": msg}
        if kind:
            headers["X-Error-Code"] = kind
        self._send(code, {"error": msg}, headers=headers)

    def _repo(self, repo_type: str, repo_id: str) -> Repo | None:
        return self.hub.repos.get((repo_type, repo_id))

    def do_GET(self):
        self._route("GET")

    def do_HEAD(self):
        self._route("HEAD")

    def do_POST(self):
        self._route("POST")

    def do_PUT(self):
        self._route("PUT")

    def do_DELETE(self):
        self._route("DELETE")

    # ------------------------------------------------------------------ routing
    def _route(self, method: str) -> None:
        url = urlparse(self.path)
        path = url.path
        self.hub.requests.append((method, path))
        with self.hub.lock:
            try:
                self._dispatch(method, path, parse_qs(url.query))
            except BrokenPipeError:
                pass

    def _dispatch(self, method: str, path: str, query: dict) -> None:
        if path == "/api/whoami-v2":
            return self._send(200, {"type": "user", "name": "tester", "fullname": "Tester", "orgs": [],
                                    "auth": {"type": "access_token", "accessToken": {"displayName": "t", "role": "write"}}})
        if path == "/api/validate-yaml":
            self._body()
            return self._send(200, {})
        if path == "/api/repos/create" and method == "POST":
            body = json.loads(self._body() or b"{}")
            repo_type = body.get("type") or "model"
            repo_id = f"{body['organization']}/{body['name']}" if body.get("organization") else body["name"]
            if self._repo(repo_type, repo_id):
                host = f"http://{self.headers['Host']}"
                return self._send(409, {"error": "You already created this repo",
                                        "url": f"{host}/{_PREFIX[repo_type]}{repo_id}"})
            self.hub.create(repo_type, repo_id, bool(body.get("private")))
            host = f"http://{self.headers['Host']}"
            return self._send(200, {"url": f"{host}/{_PREFIX[repo_type]}{repo_id}", "name": repo_id})
        if path == "/api/repos/delete" and method == "DELETE":
            body = json.loads(self._body() or b"{}")
            repo_id = f"{body['organization']}/{body['name']}" if body.get("organization") else body["name"]
            self.hub.repos.pop((body.get("type") or "model", repo_id), None)
            return self._send(200, {})
        m = re.match(r"^/api/(models|datasets|spaces)/([^/]+/[^/]+)(?:/(.*))?$", path)
        if m:
            return self._api(method, _TYPES[m.group(1)], unquote(m.group(2)), m.group(3) or "", query)
        m = re.match(r"^/(datasets/|spaces/)?([^/]+/[^/]+?)\.git/info/lfs/objects/batch$", path)
        if m and method == "POST":
            return self._lfs_batch()
        m = re.match(r"^/lfs-upload/([0-9a-f]{64})$", path)
        if m and method == "PUT":
            if self.hub.should_fail("lfs_put"):
                self._body()
                return self._error(507, "injected failure: LFS storage unavailable")
            data = self._body()
            if hashlib.sha256(data).hexdigest() != m.group(1):
                return self._error(400, "sha256 mismatch")
            self.hub.lfs[m.group(1)] = data
            return self._send(200, {})
        m = re.match(r"^/lfs-verify/([0-9a-f]{64})$", path)
        if m and method == "POST":
            self._body()
            return self._send(200, {}) if m.group(1) in self.hub.lfs else self._error(404, "object not uploaded")
        m = re.match(r"^/(datasets/|spaces/)?([^/]+/[^/]+)/resolve/([^/]+)/(.+)$", path)
        if m and method in ("GET", "HEAD"):
            repo_type = {"datasets/": "dataset", "spaces/": "space"}.get(m.group(1) or "", "model")
            return self._resolve(method, repo_type, unquote(m.group(2)), unquote(m.group(3)), unquote(m.group(4)))
        return self._error(404, f"no route for {method} {path}")

    # ------------------------------------------------------------------ /api/{type}s/{repo}/...
    def _api(self, method: str, repo_type: str, repo_id: str, rest: str, query: dict) -> None:
        repo = self._repo(repo_type, repo_id)
        if repo is None:
            return self._error(404, "Repository not found", "RepoNotFound")
        parts = rest.split("/") if rest else []
        if method == "GET" and (not parts or parts[0] == "revision"):
            rev = unquote("/".join(parts[1:])) if parts else "main"
            sha = repo.resolve(rev)
            if sha is None:
                return self._error(404, f"Invalid rev id: {rev}", "RevisionNotFound")
            return self._send(200, self._info(repo, sha))
        if method == "GET" and parts and parts[0] == "refs":
            return self._send(200, {
                "branches": [{"name": b, "ref": f"refs/heads/{b}", "targetCommit": s} for b, s in repo.branches.items()],
                "tags": [{"name": t, "ref": f"refs/tags/{t}", "targetCommit": s} for t, s in repo.tags.items()],
                "converts": [],
            })
        if method == "GET" and parts and parts[0] == "tree":
            sha = repo.resolve(parts[1] if len(parts) > 1 else "main")
            if sha is None:
                return self._error(404, "Invalid rev id", "RevisionNotFound")
            prefix = unquote("/".join(parts[2:]))
            return self._send(200, self._tree(repo, sha, prefix, recursive=query.get("recursive", ["false"])[0].lower() == "true"))
        if method == "POST" and parts and parts[0] == "paths-info":
            sha = repo.resolve(parts[1] if len(parts) > 1 else "main")
            body = self._body()
            wanted = parse_qs(body.decode()).get("paths", []) if body and not body.startswith(b"{") else json.loads(body or b"{}").get("paths", [])
            files = repo.files_at(sha)
            return self._send(200, [self._entry(p, files[p]) for p in wanted if p in files])
        if method == "POST" and parts and parts[0] == "preupload":
            if self.hub.should_fail("preupload"):
                self._body()
                return self._error(507, "injected failure: preupload")
            body = json.loads(self._body())
            out = [{"path": f["path"], "uploadMode": "lfs" if self._is_lfs(f["path"], f.get("size", 0)) else "regular",
                    "shouldIgnore": False, "oid": None} for f in body.get("files", [])]
            return self._send(200, {"files": out, "commitOid": repo.resolve(parts[1] if len(parts) > 1 else "main")})
        if method == "POST" and parts and parts[0] == "commit":
            return self._commit(repo, unquote("/".join(parts[1:])) or "main")
        if method == "POST" and parts and parts[0] == "tag":
            body = json.loads(self._body() or b"{}")
            if self.hub.should_fail("tag"):
                return self._error(507, "injected failure: tag")
            sha = repo.resolve(unquote("/".join(parts[1:])) or "main")
            if sha is None:
                return self._error(404, "Invalid rev id", "RevisionNotFound")
            if body["tag"] in repo.tags:
                return self._error(409, f"Tag {body['tag']} already exists")
            repo.tags[body["tag"]] = sha
            return self._send(200, {})
        if method == "DELETE" and parts and parts[0] == "tag":
            tag = unquote("/".join(parts[1:]))
            if repo.tags.pop(tag, None) is None:
                return self._error(404, f"Invalid rev id: {tag}", "RevisionNotFound")
            return self._send(200, {})
        if method == "POST" and parts and parts[0] == "branch":
            body = json.loads(self._body() or b"{}")
            name = unquote("/".join(parts[1:]))
            if name in repo.branches:
                return self._error(409, f"Branch {name} already exists")
            repo.branches[name] = repo.resolve(body.get("startingPoint") or "main")
            return self._send(200, {})
        if method == "DELETE" and parts and parts[0] == "branch":
            repo.branches.pop(unquote("/".join(parts[1:])), None)
            return self._send(200, {})
        return self._error(404, f"no route for {method} api/{repo_type}s/{repo_id}/{rest}")

    @staticmethod
    def _is_lfs(path: str, size: int) -> bool:
        return path.endswith(LFS_SUFFIXES) or size > 512 * 1024

    def _entry(self, path: str, data: bytes) -> dict:
        e = {"type": "file", "path": path, "size": len(data), "oid": git_blob_sha1(data)}
        if self._is_lfs(path, len(data)):
            e["lfs"] = {"oid": hashlib.sha256(data).hexdigest(), "size": len(data), "pointerSize": 134}
        return e

    def _info(self, repo: Repo, sha: str) -> dict:
        files = repo.files_at(sha)
        return {
            "id": repo.repo_id, "_id": repo.repo_id, "sha": sha, "private": repo.private, "disabled": False,
            "gated": False, "downloads": 0, "likes": 0, "tags": [], "lastModified": "2026-01-01T00:00:00.000Z",
            "createdAt": "2026-01-01T00:00:00.000Z", "author": repo.repo_id.split("/")[0],
            "siblings": [{"rfilename": p, "size": len(d)} for p, d in sorted(files.items())],
        }

    def _tree(self, repo: Repo, sha: str, prefix: str, recursive: bool) -> list[dict]:
        files = repo.files_at(sha)
        prefix = prefix.strip("/")
        out, dirs = [], set()
        for p, d in sorted(files.items()):
            if prefix and not p.startswith(prefix + "/"):
                continue
            rel = p[len(prefix) + 1:] if prefix else p
            if not recursive and "/" in rel:
                dirs.add((prefix + "/" if prefix else "") + rel.split("/")[0])
                continue
            if recursive:
                segs = rel.split("/")[:-1]
                for k in range(1, len(segs) + 1):
                    dirs.add((prefix + "/" if prefix else "") + "/".join(segs[:k]))
            out.append(self._entry(p, d))
        return [{"type": "directory", "path": d, "oid": hashlib.sha1(d.encode()).hexdigest(), "size": 0}
                for d in sorted(dirs)] + out

    def _lfs_batch(self) -> None:
        body = json.loads(self._body())
        host = f"http://{self.headers['Host']}"
        objects = []
        for o in body.get("objects", []):
            entry = {"oid": o["oid"], "size": o["size"]}
            if o["oid"] not in self.hub.lfs:
                entry["actions"] = {"upload": {"href": f"{host}/lfs-upload/{o['oid']}"},
                                    "verify": {"href": f"{host}/lfs-verify/{o['oid']}"}}
            objects.append(entry)
        self._send(200, {"transfer": "basic", "objects": objects, "hash_algo": "sha256"})

    def _commit(self, repo: Repo, rev: str) -> None:
        raw = self._body()
        if self.hub.should_fail("commit"):
            return self._error(507, "injected failure: commit")
        parent = repo.resolve(rev)
        if parent is None:
            return self._error(404, f"Invalid rev id: {rev}", "RevisionNotFound")
        files = dict(repo.files_at(parent))
        header = {}
        for line in raw.decode().splitlines():
            if not line.strip():
                continue
            item = json.loads(line)
            key, value = item["key"], item["value"]
            if key == "header":
                header = value
            elif key == "file":
                files[value["path"]] = base64.b64decode(value["content"])
            elif key == "lfsFile":
                data = self.hub.lfs.get(value["oid"])
                if data is None:
                    return self._error(400, f"LFS object {value['oid']} of {value['path']} was never uploaded")
                files[value["path"]] = data
            elif key == "deletedFile":
                files.pop(value["path"], None)
            elif key == "deletedFolder":
                for p in [p for p in files if p.startswith(value["path"].rstrip("/") + "/")]:
                    files.pop(p)
        sha = self.hub.new_sha(repo.repo_id)
        repo.commits.append((sha, files, header.get("summary", "")))
        repo.branches[rev if rev in repo.branches else "main"] = sha
        host = f"http://{self.headers['Host']}"
        self._send(200, {"success": True, "commitOid": sha,
                         "commitUrl": f"{host}/{_PREFIX[repo.repo_type]}{repo.repo_id}/commit/{sha}"})

    # ------------------------------------------------------------------ file download
    def _resolve(self, method: str, repo_type: str, repo_id: str, rev: str, path: str) -> None:
        repo = self._repo(repo_type, repo_id)
        if repo is None:
            return self._error(404, "Repository not found", "RepoNotFound")
        sha = repo.resolve(rev)
        if sha is None:
            return self._error(404, f"Invalid rev id: {rev}", "RevisionNotFound")
        files = repo.files_at(sha)
        if path not in files:
            return self._error(404, f"Entry not found: {path}", "EntryNotFound")
        data = files[path]
        headers = {"X-Repo-Commit": sha, "ETag": f'"{git_blob_sha1(data)}"'}
        if self._is_lfs(path, len(data)):
            headers["X-Linked-Etag"] = f'"{hashlib.sha256(data).hexdigest()}"'
            headers["X-Linked-Size"] = str(len(data))
        self._send(200, raw=data, headers=headers, head=method == "HEAD")


class HubServer:
    """``with HubServer() as hub: os.environ["HF_ENDPOINT"] = hub.url``."""

    def __init__(self) -> None:
        self.hub = Hub()
        handler = type("BoundHandler", (Handler,), {"hub": self.hub})
        self.httpd = ThreadingHTTPServer(("127.0.0.1", 0), handler)
        self.httpd.daemon_threads = True
        self.url = f"http://127.0.0.1:{self.httpd.server_address[1]}"
        self.thread = threading.Thread(target=self.httpd.serve_forever, daemon=True)

    def start(self) -> "HubServer":
        self.thread.start()
        return self

    def stop(self) -> None:
        self.httpd.shutdown()
        self.httpd.server_close()

    def __enter__(self) -> "HubServer":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()


if __name__ == "__main__":  # manual use: python tests/hub_server.py
    import time

    with HubServer() as s:
        print(f"HF_ENDPOINT={s.url} HF_HUB_DISABLE_XET=1")
        while True:
            time.sleep(3600)
