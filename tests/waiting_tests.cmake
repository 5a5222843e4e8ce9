# Read by ctest after the discovered tests (TEST_INCLUDE_FILES, tests/CMakeLists.txt).
#
# Every test takes one of the machine's CPU slots (RESOURCE_GROUPS "cpus:1"), except those listed
# here: their time is spent waiting, not working (a replay paced at real time, Slurm's scheduler and
# its requeue delay, an idle timeout or a heartbeat that must run out); each used under 10 % of a
# core, measured alone (docs/benchmarks.md, "Build and CI"). With a resource spec (scripts/test.sh
# writes one, a slot per core) ctest runs them beside the tests that work rather than in their
# slots; without one it ignores the groups. A name here that no test has is simply unused.
set(pr_waiting_tests
  LiveGraph.ARecordingReplayedAt1xEqualsOffline
  LiveGraph.AReceiverKilledMidSessionKeepsItsSequencesAndARestartAddsNoDuplicates
  LiveGraph.AClientKilledMidStreamIsEndedByTheIdleTimeoutAndItsResultsKept
  LiveGraph.AClientThatStartsBeforeTheReceiverWorksOnceItIsUp
  LiveGraph.ThePythonClientConnectsWithCurveKeysAndWithoutThemIsRefused
  LiveGraph.SigtermEndsTheSessionCleanly
  SlurmCluster.KilledTaskIsCancelledFailsAfterokAndRequeueRunsItAgain
  SlurmCluster.ArrayTasksWriteFilesAndAfterokJobRunsAfterAll
  FanIn.ASenderKilledMidStreamIsNamedAndTheReceiverExits70WithNoDataset
  CurveLink.AKeyNotInTheAllowListIsRefusedAndLogged
  CurveLink.ASenderWithoutKeysIsRefusedAndLogged
  ZmqLink.HeartbeatsKeepAStalledSenderAlive)

# gtest_discover_tests leaves each executable's test names in <executable>_TESTS.
cmake_policy(PUSH)
cmake_policy(VERSION 3.22)  # if(IN_LIST)
get_cmake_property(pr_variables VARIABLES)
foreach(var ${pr_variables})
  if(var MATCHES "_tests_TESTS$")
    foreach(t ${${var}})
      if(NOT t IN_LIST pr_waiting_tests)
        set_tests_properties(${t} PROPERTIES RESOURCE_GROUPS "cpus:1")
      endif()
    endforeach()
  endif()
endforeach()
cmake_policy(POP)
