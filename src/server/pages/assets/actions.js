// What the dashboard does besides showing: sort a table by a heading, show how long jobs
// took, compare the ticked runs, cancel a job, and submit a rerun. Writes go to the same API
// as curl's, with the API token as a bearer header: the read cookie never writes, so a server
// with a token asks for it once (kept in this tab's sessionStorage only).
"use strict";
(function () {
  const TOKEN_KEY = "pegq-api-token";

  // Durations: from start to finish, or to now for a running job.
  function formatSeconds(s) {
    if (s < 60) return `${s.toFixed(1)} s`;
    if (s < 3600) return `${Math.floor(s / 60)} min ${Math.round(s % 60)} s`;
    return `${Math.floor(s / 3600)} h ${Math.round((s % 3600) / 60)} min`;
  }
  function showDurations() {
    document.querySelectorAll("[data-duration]").forEach((cell) => {
      const started = Date.parse(cell.dataset.started);
      if (Number.isNaN(started)) return;
      const finished = Date.parse(cell.dataset.finished);
      const seconds = ((Number.isNaN(finished) ? Date.now() : finished) - started) / 1000;
      cell.dataset.value = String(seconds);
      cell.textContent = formatSeconds(Math.max(seconds, 0));
    });
  }
  showDurations();
  if (document.querySelector("[data-duration][data-finished='']")) setInterval(showDurations, 1000);

  // Sorting: a click on a heading sorts by its column, a second click reverses.
  document.querySelectorAll("table.sortable th[data-sort]").forEach((th) => {
    th.tabIndex = 0;
    th.addEventListener("click", () => {
      const table = th.closest("table");
      const column = Array.from(th.parentNode.children).indexOf(th);
      const numeric = th.dataset.sort === "number";
      const ascending = th.getAttribute("aria-sort") !== "ascending";
      table.querySelectorAll("th[aria-sort]").forEach((h) => h.removeAttribute("aria-sort"));
      th.setAttribute("aria-sort", ascending ? "ascending" : "descending");
      const key = (row) => {
        const cell = row.children[column];
        const text = cell.dataset.value ?? cell.textContent.trim();
        if (!numeric) return text.toLowerCase();
        const n = parseFloat(text);
        return Number.isNaN(n) ? -Infinity : n;
      };
      const body = table.tBodies[0];
      const rows = Array.from(body.rows);
      rows.sort((a, b) => {
        const [x, y] = [key(a), key(b)];
        const order = x < y ? -1 : x > y ? 1 : 0;
        return ascending ? order : -order;
      });
      rows.forEach((r) => body.appendChild(r));
    });
  });

  // Compare: the ticked runs of the kind the button names.
  const compare = document.getElementById("compare");
  if (compare) {
    compare.addEventListener("submit", (event) => {
      event.preventDefault();
      const kind = event.submitter ? event.submitter.dataset.compare : "weights";
      const ids = Array.from(document.querySelectorAll(`input[data-compare-kind="${kind}"]:checked`), (c) => c.value);
      if (ids.length === 0) {
        showError(`Tick the ${kind === "weights" ? "trainings" : "evaluations"} to compare first.`);
        return;
      }
      location.href = `/ui/compare?${kind}=${ids.join(",")}`;
    });
  }

  function showError(text) {
    const box = document.querySelector(".action-error");
    if (!box) return;
    box.textContent = text;
    box.hidden = false;
  }

  // A write: with the token if one is kept; asked for once if the server wants it.
  async function write(method, url, body) {
    const headers = {};
    const token = sessionStorage.getItem(TOKEN_KEY);
    if (token) headers.Authorization = `Bearer ${token}`;
    if (body !== undefined) headers["Content-Type"] = "application/json";
    const response = await fetch(url, { method, headers, body: body === undefined ? undefined : JSON.stringify(body) });
    if (response.status === 401 || response.status === 403) {
      const answer = await response.json().catch(() => ({}));
      const asked = await askForToken(answer.error ? answer.error.message : "this server takes writes only with its API token");
      if (asked) return write(method, url, body);
    }
    return response;
  }

  // The token form, shown in place of the error line until a token is given.
  function askForToken(why) {
    return new Promise((resolve) => {
      let form = document.querySelector("form.token");
      if (!form) {
        form = document.createElement("form");
        form.className = "token";
        form.innerHTML =
          '<label><span class="why"></span> <input type="password" name="api_token" autocomplete="off" placeholder="PEGQ_API_TOKEN"></label> <button type="submit">Use token</button>';
        (document.querySelector(".action-error") || document.querySelector("main h1")).after(form);
      }
      form.querySelector(".why").textContent = `${why}:`;
      form.hidden = false;
      form.onsubmit = (event) => {
        event.preventDefault();
        const token = form.querySelector("input").value.trim();
        if (!token) return;
        sessionStorage.setItem(TOKEN_KEY, token);
        form.hidden = true;
        resolve(true);
      };
    });
  }

  async function errorText(response) {
    const answer = await response.json().catch(() => ({}));
    const e = answer.error || {};
    return `${response.status}: ${e.message || response.statusText}${e.field ? ` (field ${e.field})` : ""}`;
  }

  // Cancel: the job keeps what it computed; the live events show its new status.
  document.querySelectorAll("button[data-cancel]").forEach((button) => {
    button.addEventListener("click", async () => {
      button.disabled = true;
      const response = await write("POST", `/v1/jobs/${button.dataset.cancel}/cancel`);
      if (response.status === 202) {
        button.textContent = "Cancelling";
      } else {
        button.disabled = false;
        showError(`Cannot cancel job ${button.dataset.cancel}: ${await errorText(response)}`);
      }
    });
  });

  // Rerun with changes: the form's JSON goes to POST /v1/jobs as curl would send it.
  const rerun = document.querySelector("form.rerun");
  if (rerun) {
    rerun.addEventListener("submit", async (event) => {
      event.preventDefault();
      let params;
      try {
        params = JSON.parse(rerun.querySelector("textarea[name=params]").value);
      } catch (e) {
        showError(`The parameters are not valid JSON: ${e.message}`);
        return;
      }
      const request = { kind: rerun.dataset.kind, params };
      const name = rerun.querySelector("input[name=name]").value.trim();
      if (name) request.name = name;
      const response = await write("POST", "/v1/jobs", request);
      if (response.status !== 202) {
        showError(await errorText(response));
        return;
      }
      const job = await response.json();
      const result = job.result || {};
      location.href =
        result.weights_id !== undefined
          ? "/?kind=train"
          : result.evaluation_id !== undefined
            ? `/ui/evaluations/${result.evaluation_id}`
            : result.study_id !== undefined
              ? `/ui/studies/${result.study_id}`
              : "/";
    });
  }
})();
