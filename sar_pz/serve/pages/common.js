"use strict";
// Shared by the pages. Every text from the server goes in with textContent, never as HTML.
window.sarpz = {
  el: function (tag, cls, text) {
    const node = document.createElement(tag);
    if (cls) node.className = cls;
    if (text !== undefined && text !== null) node.textContent = String(text);
    return node;
  },
  cell: function (c) { return "(" + c[0] + "," + c[1] + ")"; },
  fact: function (f) {
    const what = { poi: "safe place", clear: "all clear" }[f.category] || f.category;
    return what + " at " + (f.location || window.sarpz.cell(f.cell));
  },
  token: function () {
    const parts = location.pathname.split("/");
    return parts[2] || "";
  },
};
