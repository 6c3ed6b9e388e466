"use strict";
(function () {
  const S = window.sarpz;
  const token = S.token();
  function render(doc) {
    document.getElementById("status").textContent = "scenario " + doc.scenario + "; people at " +
      doc.seats.join(", ") + "; a cycle every " + doc.step_seconds + " s; replies wait " + doc.reply_seconds + " s";
    const body = document.querySelector("#sessions tbody");
    body.replaceChildren();
    doc.sessions.forEach(function (s) {
      const tr = S.el("tr");
      [s.session, s.status, s.cycle, s.outcome || "", s.collisions, s.utterances].forEach(function (v) {
        tr.appendChild(S.el("td", "", v));
      });
      const seats = S.el("td");
      s.seats.forEach(function (seat) {
        const div = S.el("div", "seat");
        div.appendChild(S.el("span", "", seat.seat + ": " + (seat.connected ? "connected" : seat.joined ? "joined" : "not joined") +
          (seat.asked ? ", asked" : "") + " "));
        const a = S.el("a", "", "link");
        a.href = location.origin + "/seat/" + encodeURIComponent(seat.token);
        a.rel = "noreferrer";
        div.appendChild(a);
        seats.appendChild(div);
      });
      tr.appendChild(seats);
      const tx = S.el("td");
      const dl = S.el("a", "", s.session + ".jsonl");
      dl.href = "/operator/" + encodeURIComponent(token) + "/transcript/" + encodeURIComponent(s.session);
      tx.appendChild(dl);
      tr.appendChild(tx);
      body.appendChild(tr);
    });
  }
  function poll() {
    fetch("/api/operator/" + encodeURIComponent(token) + "/state", { cache: "no-store" })
      .then(function (r) { if (!r.ok) throw new Error(r.status === 403 ? "this link is not valid" : "error " + r.status); return r.json(); })
      .then(render)
      .catch(function (err) { document.getElementById("status").textContent = String(err.message || err); })
      .finally(function () { setTimeout(poll, 1000); });
  }
  poll();
})();
