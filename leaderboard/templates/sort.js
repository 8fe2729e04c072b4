// Click a header of a table.board to sort its rows by that column: the first click puts the
// best values first (the header's data-better says whether lower or higher is better), the
// next click reverses. Empty cells always go last; ties keep the published order (data-order).
(function () {
  "use strict";
  function value(row, idx, type) {
    var cell = row.cells[idx];
    if (type === "text") { return cell.textContent.trim().toLowerCase(); }
    var v = cell.getAttribute("data-v");
    return v === null || v === "" ? null : parseFloat(v);
  }
  function order(row) { return parseInt(row.getAttribute("data-order"), 10); }
  function sortBy(table, th) {
    var idx = th.cellIndex;
    var type = th.getAttribute("data-type") || "num";
    var first = th.getAttribute("data-better") === "higher" ? "descending" : "ascending";
    var dir = th.getAttribute("aria-sort") === first
      ? (first === "ascending" ? "descending" : "ascending") : first;
    var sign = dir === "ascending" ? 1 : -1;
    var body = table.tBodies[0];
    var rows = Array.prototype.slice.call(body.rows);
    rows.sort(function (a, b) {
      var x = value(a, idx, type), y = value(b, idx, type);
      if (x === null || y === null) {
        if (x === y) { return order(a) - order(b); }
        return x === null ? 1 : -1;
      }
      if (x < y) { return -sign; }
      if (x > y) { return sign; }
      return order(a) - order(b);
    });
    rows.forEach(function (r) { body.appendChild(r); });
    Array.prototype.forEach.call(table.tHead.rows[0].cells, function (c) {
      c.removeAttribute("aria-sort");
    });
    th.setAttribute("aria-sort", dir);
  }
  Array.prototype.forEach.call(document.querySelectorAll("table.board"), function (table) {
    Array.prototype.forEach.call(table.tHead.querySelectorAll("th[data-sortable]"), function (th) {
      th.tabIndex = 0;
      th.addEventListener("click", function () { sortBy(table, th); });
      th.addEventListener("keydown", function (e) {
        if (e.key === "Enter" || e.key === " ") { e.preventDefault(); sortBy(table, th); }
      });
    });
  });
})();
