-- wrk script for benchmarks/load_service.py --driver wrk: POST the binary body in $DME_WRK_BODY to the path and
-- query in $DME_WRK_PATH; count responses by status; print one JSON line of results when done.
--   DME_WRK_BODY=part.f32 DME_WRK_PATH='/v1/infer/part?instruction=pull&k=1' wrk -t1 -c32 -d30s -s wrk_post.lua URL
local f = assert(io.open(os.getenv("DME_WRK_BODY"), "rb"))
wrk.method = "POST"
wrk.body = f:read("*all")
f:close()
wrk.path = os.getenv("DME_WRK_PATH")
wrk.headers["Content-Type"] = "application/octet-stream"

statuses = {}  -- global: done() reads each thread's copy with thread:get
local threads = {}

function setup(thread)
  table.insert(threads, thread)
end

function init(args)
  statuses = {}
end

function response(status, headers, body)
  statuses[status] = (statuses[status] or 0) + 1
end

function done(summary, latency, requests)
  local counts = {}
  for _, t in ipairs(threads) do
    local s = t:get("statuses") or {}
    for code, n in pairs(s) do
      counts[code] = (counts[code] or 0) + n
    end
  end
  local parts = {}
  for code, n in pairs(counts) do
    table.insert(parts, string.format('"%d": %d', code, n))
  end
  local e = summary.errors
  io.write(string.format(
    'WRK_JSON {"requests": %d, "duration_us": %d, "p50_us": %d, "p99_us": %d, "mean_us": %.1f, '
      .. '"connect": %d, "read": %d, "write": %d, "status": %d, "timeout": %d, "statuses": {%s}}\n',
    summary.requests, summary.duration, latency:percentile(50), latency:percentile(99), latency.mean,
    e.connect, e.read, e.write, e.status, e.timeout, table.concat(parts, ", ")))
end
