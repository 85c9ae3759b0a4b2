// The farm console's one script: keeps a page's numbers live by polling the JSON views under
// /console/api/ (strings are written as text; the job page's label and gallery sections come
// as markup the server escaped). No framework, no build step; embedded in the binary.
(function () {
  'use strict';
  var POLL_MS = 1000;

  function each(sel, f) {
    Array.prototype.forEach.call(document.querySelectorAll(sel), f);
  }
  function setText(sel, text) {
    each(sel, function (e) { e.textContent = text; });
  }

  function applyJob(j) {
    var job = '[data-job="' + j.job + '"]';
    each(job + '[data-state]', function (e) {
      e.textContent = j.state;
      e.className = 'state ' + j.state;
    });
    j.phases.forEach(function (p) {
      var total = Math.max(p.total, 1);
      each('progress' + job + '[data-phase="' + p.name + '"]', function (e) {
        e.max = total;
        e.value = p.done;
      });
      var t = p.done + ' / ' + total;
      if (p.running) { t += ', ' + p.running + ' running'; }
      if (p.quarantined) { t += ', ' + p.quarantined + ' quarantined'; }
      setText(job + '[data-phase-text="' + p.name + '"]', t);
      setText(job + '[data-phase-rate="' + p.name + '"]', p.rate_per_s.toFixed(2) + '/s');
      setText(job + '[data-phase-eta="' + p.name + '"]', p.eta || '\u2014');
    });
    setText(job + '[data-quarantined]', String(j.quarantined));
    setText(job + '[data-scenarios]', j.scenarios ? String(j.scenarios) : '\u2014');
  }

  function poll(url, apply, again) {
    fetch(url, { credentials: 'same-origin', cache: 'no-store' })
      .then(function (r) {
        if (r.status === 401) { window.location.href = '/console/login'; return null; }
        return r.ok ? r.json() : null;
      })
      .then(function (v) {
        var more = true;
        if (v) { more = apply(v) !== false; }
        if (more) { window.setTimeout(function () { poll(url, apply, again); }, again); }
      })
      .catch(function () { window.setTimeout(function () { poll(url, apply, again); }, again * 3); });
  }

  // A job submitted since the page was drawn: its row, built as the server draws it, with
  // every string written as text.
  function addJobRow(table, j) {
    var r = table.insertRow(1);
    var cell = function () { return r.insertCell(-1); };
    var a = document.createElement('a');
    a.href = '/console/jobs/' + j.job;
    a.textContent = String(j.job);
    cell().appendChild(a);
    var st = cell();
    st.setAttribute('data-job', String(j.job));
    st.setAttribute('data-state', '');
    var out = cell();
    out.className = 'out';
    out.textContent = j.out;
    ['label', 'shard'].forEach(function (name) {
      var c = cell();
      var p = document.createElement('progress');
      p.setAttribute('data-job', String(j.job));
      p.setAttribute('data-phase', name);
      var t = document.createElement('span');
      t.setAttribute('data-job', String(j.job));
      t.setAttribute('data-phase-text', name);
      c.appendChild(p);
      c.appendChild(document.createTextNode(' '));
      c.appendChild(t);
      var rate = cell();
      rate.setAttribute('data-job', String(j.job));
      rate.setAttribute('data-phase-rate', name);
      var eta = cell();
      eta.setAttribute('data-job', String(j.job));
      eta.setAttribute('data-phase-eta', name);
    });
    var q = cell();
    q.setAttribute('data-job', String(j.job));
    q.setAttribute('data-quarantined', '');
    var n = cell();
    n.setAttribute('data-job', String(j.job));
    n.setAttribute('data-scenarios', '');
  }

  function jobsPage(table) {
    poll('/console/api/jobs', function (v) {
      var shown = {};
      each('#jobs td[data-state]', function (e) { shown[e.getAttribute('data-job')] = true; });
      v.jobs.forEach(function (j) {
        if (!shown[String(j.job)]) { addJobRow(table, j); }
        applyJob(j);
      });
      var running = v.jobs.filter(function (j) { return !j.over; }).length;
      setText('#summary', running + ' running, ' + v.jobs.length + ' listed, ' + v.workers + ' workers registered');
    }, POLL_MS);
  }

  function jobPage(section) {
    var id = section.getAttribute('data-job');
    var version = null;
    poll('/console/api/jobs/' + id, function (j) {
      applyJob(j);
      if (j.sections_version !== version) {
        if (version !== null) {
          document.getElementById('labels').innerHTML = j.labels_html;
          document.getElementById('gallery').innerHTML = j.gallery_html;
        }
        version = j.sections_version;
      }
      // Over and read (or nothing to read): nothing more will change.
      return !(j.over && ['ready', 'failed', 'none'].indexOf(j.sections_version) >= 0);
    }, POLL_MS);
  }

  function workersPage(table) {
    poll('/console/api/workers', function (v) {
      while (table.rows.length > 1) { table.deleteRow(1); }
      v.workers.forEach(function (w) {
        var r = table.insertRow(-1);
        var last = w.last_lease
          ? 'job ' + w.last_lease.job + ' task ' + w.last_lease.task + ', ' + Math.round(w.last_lease.s_ago) + ' s ago'
          : '\u2014';
        [w.name, w.id, w.threads, w.leases, last, Math.round(w.last_seen_s) + ' s ago', w.completed, w.per_minute.toFixed(1)]
          .forEach(function (x) { r.insertCell(-1).textContent = String(x); });
      });
    }, 2 * POLL_MS);
  }

  document.addEventListener('DOMContentLoaded', function () {
    var labels = document.getElementById('labels');
    var workers = document.getElementById('workers');
    var jobs = document.getElementById('jobs');
    if (jobs) { jobsPage(jobs); }
    else if (labels) { jobPage(labels); }
    else if (workers) { workersPage(workers); }
  });
}());
