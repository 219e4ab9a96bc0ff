/* A study page's runs table (docs/outputs.md, "The pages"): a click on a column's head sorts
   by it (numbers as numbers, again to reverse), the words typed in the filter box keep the
   rows that hold all of them. */
(function () {
  "use strict";
  var table = document.getElementById("runs-table");
  var filter = document.getElementById("runs-filter");
  var count = document.getElementById("runs-shown");
  if (!table) { return; }
  var body = table.tBodies[0];
  function key(row, column) {
    var text = row.cells[column].textContent.trim();
    var value = parseFloat(text);
    return isNaN(value) || !/^[-+]?[0-9.]/.test(text) ? [1, text.toLowerCase()] : [0, value];
  }
  Array.prototype.forEach.call(table.tHead.rows[0].cells, function (head, column) {
    head.classList.add("sortable");
    head.setAttribute("role", "button");
    head.addEventListener("click", function () {
      var descending = head.getAttribute("data-sorted") === "ascending";
      Array.prototype.forEach.call(table.tHead.rows[0].cells, function (other) {
        other.removeAttribute("data-sorted");
      });
      head.setAttribute("data-sorted", descending ? "descending" : "ascending");
      var rows = Array.prototype.slice.call(body.rows);
      rows.sort(function (a, b) {
        var x = key(a, column), y = key(b, column);
        var order = x[0] - y[0] || (x[1] < y[1] ? -1 : x[1] > y[1] ? 1 : 0);
        return descending ? -order : order;
      });
      rows.forEach(function (row) { body.appendChild(row); });
    });
  });
  if (filter) {
    filter.addEventListener("input", function () {
      var words = filter.value.toLowerCase().split(/\s+/).filter(Boolean), shown = 0;
      Array.prototype.forEach.call(body.rows, function (row) {
        var text = row.textContent.toLowerCase();
        var keep = words.every(function (word) { return text.indexOf(word) >= 0; });
        row.hidden = !keep;
        shown += keep ? 1 : 0;
      });
      if (count) { count.textContent = shown + " of " + body.rows.length + " runs shown"; }
    });
  }
})();
